"""The gait library: fixed points of the published gaits, validation of the file."""
import copy

import numpy as np
import pytest
import yaml

from biped_core.errors import ConfigError, UnknownGaitError
from biped_core.library import DEFAULT_LIBRARY_FILE, library_document, parse_library
from biped_core.model import NU
from biped_core.poincare import poincare_map


@pytest.mark.parametrize("gait", ["gait1", "gait2"])
def test_library_fixed_points_are_periodic(sim, library, published, settings, gait):
    g = library.gait(gait)
    assert g.source == "published"
    res = np.linalg.norm(poincare_map(sim, g.x_star, g.x_star, np.zeros(NU),
                                      settings(gait).strict()) - g.x_star)
    assert res < 1e-9
    assert g.residual < 1e-9
    # The exact fixed point is near the printed one (4-digit printing).
    assert np.max(np.abs(g.x_star - published[gait])) < 1e-3
    assert np.allclose(g.x_plus, sim.model.impact_map(g.x_star), atol=1e-14)


@pytest.mark.parametrize("gait", ["gait1", "gait2"])
def test_open_loop_map_is_unstable_as_in_table2(library, gait):
    """docs/model.md check 3: the largest eigenvalue negative, outside the unit circle; one
    near 0.89."""
    ev = [complex(re, im) for re, im in library.gait(gait).eigenvalues_open_loop]
    assert ev[0].real < -1.0 and abs(ev[0].imag) < 1e-9
    assert any(abs(e - 0.89) < 0.02 for e in ev)


def test_library_file_says_what_is_published_and_what_computed():
    doc = yaml.safe_load(DEFAULT_LIBRARY_FILE.read_text())
    for g in doc["gaits"].values():
        assert g["source"] in ("published", "designed")
        assert "x_star" in g["computed"]
        if g["source"] == "published":
            assert len(g["published"]["x_minus"]) == 16


def test_library_round_trips(library):
    again = parse_library(library_document(library))
    for name, g in library.gaits.items():
        assert np.array_equal(again.gait(name).x_star, g.x_star)
        for k, K in g.gains.items():
            assert np.array_equal(again.gait(name).gains[k], K)


def test_malformed_library_is_rejected_with_the_field_named(library):
    doc = library_document(library)
    broken = copy.deepcopy(doc)
    del broken["gaits"]["gait1"]["computed"]["x_star"]
    with pytest.raises(ConfigError, match=r"gaits.gait1.computed: missing field 'x_star'"):
        parse_library(broken, "lib.yaml")
    broken = copy.deepcopy(doc)
    broken["gaits"]["gait2"]["computed"]["x_plus"] = [0.0] * 15
    with pytest.raises(ConfigError, match="x_plus: expected 16 numbers"):
        parse_library(broken)
    broken = copy.deepcopy(doc)
    broken["gaits"]["gait2"]["computed"]["x_star"][3] = float("nan")
    with pytest.raises(ConfigError, match="NaN"):
        parse_library(broken)


def test_unknown_gait_names_the_available_ones(library):
    with pytest.raises(UnknownGaitError, match="unknown gait 'gait9'.*gait1, gait2"):
        library.gait("gait9")
