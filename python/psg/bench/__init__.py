"""Benchmarks: ``python -m psg.bench NAME [--json] ...``. One module per benchmark."""
