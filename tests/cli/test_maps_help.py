"""The help of `output.maps` (--maps) names every map the file holds: R and M for state feedback, and for
output feedback also N and L (pipeline.OUTFB_MAPS_KEYS, what output_feedback_maps_npz writes), each with its
shape."""

import re

from mesocircuit.realizations.output_feedback import OUTFB_MAPS_KEYS
from mesocircuit.spec.schema import key


def test_the_maps_help_names_the_four_output_feedback_maps_with_their_shapes():
    text = key("output.maps").help
    for name in ("R", "N", "M", "L", "C"):
        shape = re.match(r"\(([^)]*)\)", OUTFB_MAPS_KEYS[name]).group(1).replace(" ", "")
        assert f"{name} ({shape})" in text, (name, shape, text)
