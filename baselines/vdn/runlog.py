"""A training run's record: log.csv (one row per epoch) and curves.png (losses and validation AP)."""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import pandas as pd

from pointer10k import fileio

LOG_COLUMNS = ["epoch", "lr", "loss", "loss_heatmap", "loss_scalar", "scalar_weight", "ap_kp", "ap_vd", "ap_mean",
               "seconds"]


def write_log(history: list[dict[str, Any]], out: Path) -> None:
    """log.csv and curves.png, each written atomically."""
    frame = pd.DataFrame(history, columns=LOG_COLUMNS)
    fileio.atomic_write_text(out / "log.csv", frame.to_csv(index=False, float_format="%.6g"), force=True)
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (ax_loss, ax_ap) = plt.subplots(1, 2, figsize=(10, 4))
    ax_loss.plot(frame["epoch"], frame["loss_heatmap"], label="MSE(H)")
    ax_loss.plot(frame["epoch"], frame["loss_scalar"], label="MSE(V)")
    ax_loss.set(xlabel="epoch", ylabel="loss", yscale="log", title="training loss")
    ax_loss.legend()
    val = frame.dropna(subset=["ap_kp"])
    ax_ap.plot(val["epoch"], val["ap_kp"], "o-", label="AP$^{kp}$")
    ax_ap.plot(val["epoch"], val["ap_vd"], "s-", label="AP$^{vd}$")
    ax_ap.set(xlabel="epoch", ylabel="AP", ylim=(0, 1), title="validation")
    ax_ap.legend()
    fig.tight_layout()
    png = io.BytesIO()
    fig.savefig(png, format="png", dpi=100)
    fileio.atomic_write_bytes(out / "curves.png", png.getvalue(), force=True)
    plt.close(fig)
