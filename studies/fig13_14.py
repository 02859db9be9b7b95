"""Paper Figs. 13-14: wire tension variation over the Fig. 9 manoeuvre and its spectrum.

Fig. 13: tension of each wire minus its equilibrium (the constant
gravity-cancelling tension of Eq. 30), in N, over the whole 3.0 s record.
Fig. 14: its one-sided amplitude spectrum: the record minus its mean, a Hann
window, zero-padded FFT, scaled so that a sinusoid of amplitude A inside the
record shows as A (N).

Separating the resonance from the manoeuvre: the manoeuvre's own tension
variation (pulley inertia times the gimbals' vertical acceleration, pulley
friction against their speed) lies at the bang-bang torque's frequencies,
0.5 Hz and its harmonics, and falls off above them.  ``tension_peak_hz`` is the
frequency of the largest peak above ``CUT_OFF_HZ`` = 3 Hz (and below 40 Hz) of
the mean of the wires' amplitude spectra.  The servo's closed-loop resonance
rings after each torque step and each reversal of a wire's pay-out.

Model against paper: the tension servo's natural frequency is 7.8 Hz
(``TensionLoopParams``, paper Fig. 14) with damping 0.1; a lightly damped peak
lies at ``f_n·sqrt(1 − 2ζ²)`` = 7.72 Hz, and the smoothed Coulomb friction
(``tanh(ℓ̇/v_ε)``, a viscous term at low pay-out speed) coupled with the arm
lowers it slightly (about 7.7 Hz with the defaults).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from studies._common import WIRE_LABELS, Fig9Run, fig09_run, main, panels, save_figure

CUT_OFF_HZ = 3.0
"""Spectral peaks below this frequency (Hz) belong to the manoeuvre, not to the resonance."""
UPPER_HZ = 40.0
"""Highest frequency searched and plotted, in Hz."""
FFT_LENGTH = 2**16
"""Zero-padded FFT length (samples): 0.015 Hz bins at the 1 kHz record."""


def tension_variation_N(run: Fig9Run) -> np.ndarray:
    """Tension minus its equilibrium per wire in N, shape (K, nw)."""
    return run.ground.wire_tension - run.nominal_tensions_N


def amplitude_spectrum_N(signal: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Frequencies (Hz) and Hann-windowed amplitude spectra (N) of ``signal`` (K, nw) at step ``dt_s``."""
    window = np.hanning(signal.shape[0])
    centred = signal - signal.mean(axis=0)
    spectrum = np.abs(np.fft.rfft(centred * window[:, None], FFT_LENGTH, axis=0)) * 2.0 / window.sum()
    return np.fft.rfftfreq(FFT_LENGTH, dt_s), spectrum


def spectrum(run: Fig9Run) -> tuple[np.ndarray, np.ndarray]:
    """Frequencies (Hz) and amplitude spectra (N) of the tension variation, shape (F,), (F, nw)."""
    t = run.ground.t
    return amplitude_spectrum_N(tension_variation_N(run), float(t[1] - t[0]))


def resonance_peak_hz(frequency_hz: np.ndarray, amplitude_N: np.ndarray) -> float:
    """Frequency (Hz) of the largest peak of the wires' mean spectrum in (CUT_OFF_HZ, UPPER_HZ)."""
    band = (frequency_hz > CUT_OFF_HZ) & (frequency_hz < UPPER_HZ)
    mean = amplitude_N.mean(axis=1)
    return float(frequency_hz[band][np.argmax(mean[band])])


def figures(run: Fig9Run) -> dict[str, float]:
    """Resonance peak of the tension spectrum (Hz) and the largest tension variation (N)."""
    frequency, amplitude = spectrum(run)
    return {
        "tension_peak_hz": resonance_peak_hz(frequency, amplitude),
        "max_tension_variation_N": float(np.max(np.abs(tension_variation_N(run)))),
    }


def plot_time(run: Fig9Run, out_dir: Path) -> Path:
    """Fig. 13: tension variation per wire against time."""
    variation = tension_variation_N(run)
    fig, axes = panels(variation.shape[1], "Fig. 13: tension variation from equilibrium")
    for k, ax in enumerate(axes):
        ax.plot(run.ground.t, variation[:, k])
        ax.set_ylabel(f"{WIRE_LABELS[k]} (N)")
        ax.grid(True, alpha=0.3)
    return save_figure(fig, out_dir, "fig13_tension")


def plot_spectrum(run: Fig9Run, out_dir: Path) -> Path:
    """Fig. 14: amplitude spectra of the tension variation, with the cut-off and the peak."""
    frequency, amplitude = spectrum(run)
    peak = resonance_peak_hz(frequency, amplitude)
    shown = frequency <= UPPER_HZ
    fig, axes = panels(1, "Fig. 14: tension variation in the frequency domain")
    ax = axes[0]
    for k, style in zip(range(amplitude.shape[1]), ("-", "--")):
        ax.semilogy(frequency[shown], amplitude[shown, k], style, label=WIRE_LABELS[k])
    ax.axvline(CUT_OFF_HZ, color="grey", lw=0.8, ls=":", label=f"cut-off {CUT_OFF_HZ:g} Hz")
    ax.axvline(peak, color="red", lw=0.8, label=f"peak {peak:.2f} Hz")
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("amplitude (N)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize="small")
    return save_figure(fig, out_dir, "fig14_tension_spectrum")


def study(out_dir: Path) -> dict[str, float]:
    """Run the Figs. 13-14 study: write its PNGs into ``out_dir`` and return its figures."""
    run = fig09_run()
    plot_time(run, out_dir)
    plot_spectrum(run, out_dir)
    return figures(run)


if __name__ == "__main__":
    main("fig13_14")
