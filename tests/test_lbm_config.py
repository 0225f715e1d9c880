"""The lbm fluid map: defaults, units and clear errors (field, value, what is allowed)."""

import pytest

from lbm_worker import config
from lbm_worker.validation import channel_fluid
from protocol.errors import SetupError


def _err(fm) -> SetupError:
    with pytest.raises(SetupError) as e:
        config.parse(fm)
    return e.value


def test_defaults_and_lb_step():
    cfg = config.parse(channel_fluid(50))
    assert (cfg.nx, cfg.ny) == (250, 50)
    assert cfg.tau == 1.0 and cfg.psc_weighting == "nt"
    # dt = (tau - 1/2) dx^2 / (3 nu)
    assert cfg.dt_max == pytest.approx(0.5 * 1e-12 / 3e-6, rel=1e-12)


def test_dt_instead_of_tau():
    fm = channel_fluid(50)
    del fm["tau"]
    fm["dt"] = 1e-7
    assert config.parse(fm).tau == pytest.approx(0.5 + 3e-6 * 1e-7 / 1e-12)
    fm["tau"] = 1.0
    assert "both 'tau'" in _err(fm).message


@pytest.mark.parametrize(
    "change, field, needle",
    [
        ({"model": "sph"}, "model", "'lbm'"),
        ({"dx": -1.0}, "dx", "> 0"),
        ({"dx": 3e-6}, "domain", "whole multiple"),
        ({"tau": 0.5}, "tau", "[0.501, 10]"),
        ({"mu": 0.0}, "mu", "> 0"),
        ({"gravity": [1.0]}, "gravity", "[x, y]"),
        ({"psc_weighting": "foo"}, "psc_weighting", "'nt' or 'linear'"),
        ({"solid_subsamples": -2}, "solid_subsamples", "[0, 64]"),
        ({"h_over_dx": 1.5}, "h_over_dx", "belongs to the sph model"),
        ({"colour": "red"}, "colour", "not known to the lbm model"),
        ({"threads": 0}, "threads", ">= 1"),
    ],
)
def test_bad_values_name_the_field(change, field, needle):
    fm = channel_fluid(25)
    fm.update(change)
    e = _err(fm)
    assert e.field == field and needle in e.message, e.message


def test_walls_must_lie_on_a_non_periodic_side():
    fm = channel_fluid(25, walls=[{"name": "mid", "points": [[0.0, 1e-5], [2.5e-4, 1e-5]]}])
    e = _err(fm)
    assert e.field == "walls.points" and "non-periodic side" in e.message
    fm["walls"] = [{"name": "top", "points": [[0.0, 5e-5], [2.5e-4, 5e-5]], "velocity": [0.1, 0.0]}]
    assert config.parse(fm).wall_velocity("top") == (0.1, 0.0)
    fm["walls"][0]["velocity"] = [0.0, 0.1]
    assert "tangential" in _err(fm).message


def test_mach_limit_names_v_ref():
    fm = channel_fluid(25, v_ref=1.0)  # u_lb = 1 m/s * 6.67e-7 s / 2e-6 m = 0.33: Ma 0.58
    e = _err(fm)
    assert e.field == "v_ref" and "Mach" in e.message
    fm["tau"] = 0.6
    config.parse(fm)
