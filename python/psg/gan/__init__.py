"""The generative pipeline: windows in, a trained TimeGAN/TTGAN/CTTGAN run out, synthetic data back.

One concern a module, in the order data flows::

    data        resolve ``--data`` (a psg dataset, ``sines``, ``stocks``, a CSV) into scaled windows
    train       the three-phase training loop, presets, DDP
    best_of     K seeds side by side, one process each; keeps the run with the best quality score
    cli         ``python -m psg.train``: the command line over both
    log         losses.csv and the progress display
    checkpoint  weights + optimisers + RNG + config + scaler + version (``weights_only`` loads)
    generate    a run directory -> synthetic windows as a dataset (``python -m psg.generate``)
    evaluate    discriminative / predictive scores, TimeGAN protocol (``python -m psg.evaluate``)

The model definitions live in :mod:`psg.models`.
"""
