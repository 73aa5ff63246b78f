"""PCA and t-SNE pictures of real against synthetic windows (the protocol of both codebases).

The same random indices (up to 1000) are taken from both sets; each window is averaged over its features
into a length-T vector. PCA(2) is fitted on the real vectors and applied to both; t-SNE(2, perplexity 40,
300 iterations) runs on their concatenation.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def pca_tsne_plots(
    real: np.ndarray,
    synthetic: np.ndarray,
    out_dir: Path | str,
    *,
    n: int = 1000,
    seed: int = 0,
    perplexity: float = 40.0,
    tsne_iterations: int = 300,
    model: str = "",
) -> dict[str, Path]:
    """Write ``pca.png`` and ``tsne.png`` into ``out_dir``; returns their paths. ``model`` names the
    generator in the titles and legends."""
    import matplotlib

    matplotlib.use("Agg")  # files only, never a window
    import matplotlib.pyplot as plt
    from sklearn.decomposition import PCA
    from sklearn.manifold import TSNE

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    m = min(n, len(real), len(synthetic))
    idx = np.random.default_rng(seed).permutation(min(len(real), len(synthetic)))[:m]
    r = np.asarray(real)[idx].mean(axis=2)  # (m, T)
    s = np.asarray(synthetic)[idx].mean(axis=2)  # (m, T)
    pca = PCA(n_components=2).fit(r)
    tsne = TSNE(
        n_components=2,
        perplexity=min(perplexity, (2 * m - 1) / 3),
        max_iter=tsne_iterations,
        init="pca",
        random_state=seed,
    ).fit_transform(np.concatenate([r, s]))
    paths = {}
    synthetic_name = f"synthetic ({model})" if model else "synthetic"
    ratio = pca.explained_variance_ratio_
    axis_labels = {
        "pca": (f"PC 1 ({100 * ratio[0]:.0f} % of the real variance)", f"PC 2 ({100 * ratio[1]:.0f} %)"),
        "tsne": ("t-SNE 1", "t-SNE 2"),
    }
    for name, (pr, ps) in {"pca": (pca.transform(r), pca.transform(s)), "tsne": (tsne[:m], tsne[m:])}.items():
        fig, ax = plt.subplots(figsize=(5, 5))
        ax.scatter(pr[:, 0], pr[:, 1], s=6, alpha=0.3, c="tab:red", label="real")
        ax.scatter(ps[:, 0], ps[:, 1], s=6, alpha=0.3, c="tab:blue", label=synthetic_name)
        ax.set_title(
            f"{'PCA' if name == 'pca' else 't-SNE'}: real vs {synthetic_name}\n{m} windows each, "
            "each window averaged over its features",
            fontsize=10,
        )
        ax.set_xlabel(axis_labels[name][0])
        ax.set_ylabel(axis_labels[name][1])
        ax.legend()
        fig.tight_layout()
        paths[name] = out_dir / f"{name}.png"
        fig.savefig(paths[name], dpi=100)
        plt.close(fig)
    return paths
