"""The fluid map's ``scheme`` presets (sph_client.config.PRESETS): the accurate default, the
paper's force fields on request, single keys over a preset, and where the transport velocity
is switched on."""

from __future__ import annotations

import pytest

from protocol.errors import SetupError
from sph_client import config
from sph_client.validation import channel_map


def _table1_channel(**kw) -> dict:
    """Table 1's channel (b = 50e-6 m, rho0 = 1000, c0 = 10 x 0.3 m/s) at 10 per width."""
    fm = channel_map(10, length_dx=30)
    fm.update(kw)
    return fm


def test_the_default_scheme_is_the_accurate_preset():
    cfg = config.parse(_table1_channel())
    assert cfg.scheme == "accurate"
    assert (cfg.solid_model, cfg.wall_model, cfg.no_slip) == ("dummy", "auto", "mirror")
    assert cfg.midpoint_torque and cfg.traction_correction
    # 4/9 rho0 c0^2: the 4000 Pa measured on Table 1's channel (rho0 c0^2 = 9000 Pa)
    assert cfg.c0 == pytest.approx(3.0)
    assert cfg.p_transport == pytest.approx(4000.0, rel=1e-12)


def test_the_transport_pressure_scales_with_rho0_c0_squared():
    cfg = config.parse(_table1_channel(rho0=500.0, c0=6.0))
    assert cfg.p_transport == pytest.approx(4.0 / 9.0 * 500.0 * 36.0, rel=1e-12)


def test_the_paper_scheme_is_the_force_field_model():
    cfg = config.parse(_table1_channel(scheme="paper"))
    assert (cfg.solid_model, cfg.wall_model, cfg.no_slip) == ("force_field", "force_field", "adami")
    assert not cfg.midpoint_torque and not cfg.traction_correction
    assert cfg.p_transport == 0.0


def test_single_keys_override_a_preset():
    cfg = config.parse(_table1_channel(scheme="paper", solid_model="dummy", p_transport=10.0))
    assert cfg.solid_model == "dummy" and cfg.p_transport == 10.0
    assert cfg.wall_model == "force_field"  # the rest stays the preset's
    cfg = config.parse(_table1_channel(no_slip="adami", p_transport=0.0))
    assert cfg.no_slip == "adami" and cfg.p_transport == 0.0 and cfg.solid_model == "dummy"


def test_no_transport_velocity_with_a_free_surface():
    # the conformance blob: a non-periodic box with no walls, a free surface all round
    blob = {
        "model": "sph",
        "dx": 2.5e-4,
        "v_ref": 0.1,
        "domain": {"lo": [-3e-3, -3e-3], "hi": [3e-3, 3e-3], "periodic": [False, False]},
    }
    assert config.parse(blob).p_transport == 0.0
    # the channel with its top wall missing over part of its length
    fm = _table1_channel()
    L = fm["domain"]["hi"][0]
    fm["walls"][1]["points"] = [[0.0, 50e-6], [0.5 * L, 50e-6]]
    assert not config.confined(config.parse(fm))
    assert config.parse(fm).p_transport == 0.0
    # a fill region leaves part of the box empty
    fm = _table1_channel(fill=[{"box": [[0.0, 0.0], [L, 25e-6]]}])
    assert config.parse(fm).p_transport == 0.0
    # the whole top wall in two pieces still closes the box
    fm = _table1_channel()
    fm["walls"][1]["points"] = [[0.0, 50e-6], [0.5 * L, 50e-6], [L, 50e-6]]
    assert config.parse(fm).p_transport > 0.0


def test_an_unknown_scheme_is_refused():
    with pytest.raises(SetupError, match="scheme.*'accurate' or 'paper'"):
        config.parse(_table1_channel(scheme="best"))


@pytest.mark.parametrize("key", ["p_background", "density_diffusion"])
def test_pruned_keys_are_refused(key):
    with pytest.raises(SetupError, match=f"key '{key}' was removed: .*docs/sph.md"):
        config.parse(_table1_channel(**{key: 0.1}))
    with pytest.raises(SetupError, match="no_slip 'morris' was removed"):
        config.parse(_table1_channel(no_slip="morris"))
