"""Output-feedback maps show themselves in one line (a notebook or a log printed the dataclass default
before: every map's CSR arrays, about 28 KB for an 8-node ring)."""

from __future__ import annotations

from mesocircuit.core.display import REPR_LIMIT
from mesocircuit.synthesis.families import ring
from mesocircuit.synthesis.outfb import measurement, synthesize_output_feedback
from mesocircuit.synthesis.outfb.iop import synthesize_iop
from mesocircuit.synthesis.problem import SynthesisProblem


def test_output_feedback_and_iop_maps_print_one_short_line_with_their_sizes_and_cost():
    plant = ring(8, spectral_radius=0.8, actuated="even")
    meas = measurement(plant)
    sls = synthesize_output_feedback(plant, SynthesisProblem(horizon=10, locality=2, comm_speed=1.0), meas)
    iop = synthesize_iop(plant, SynthesisProblem(horizon=20), meas)
    for maps, name in ((sls, "OutputFeedbackMaps"), (iop, "IOPMaps")):
        text = repr(maps)
        assert "\n" not in text and len(text) <= REPR_LIMIT
        assert text.startswith(f"{name}('ring8', n=8, m=4, p=8, T={maps.horizon}")
        assert f"H2 {maps.h2_cost:.4g}" in text
    assert f"taps={iop.taps}" in repr(iop)
