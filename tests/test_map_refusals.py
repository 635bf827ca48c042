"""A stability map refuses a configuration that sets a parameter it varies (probe 3, E2): BadInput (exit status 2,
one line naming the option and the map parameter) before any cell; a hand_eye_angle map keeps the hand_eye row's
other components."""
import dataclasses

import pytest

from drakevs.cli import EXIT_BAD_INPUT, main
from drakevs.config import RunConfig
from drakevs.errors import BadInput
from drakevs.stability_map import MAP_OPTIONS, MAP_PARAMETERS, check_map, configure


def _set(config, name, value):
    path = MAP_PARAMETERS[name][0]
    section, _, field = path.rpartition(".")
    if not section:
        return config.replace(**{field: value})
    return config.replace(**{section: dataclasses.replace(getattr(config, section), **{field: value})})


OWN_VALUES = {"depth_scale": 1.5, "focal_scale": 1.2, "latency_steps": 2, "pixel_noise_px": 0.5, "gain": 0.8,
              "hand_eye_angle": (0.0, 0.0, 0.0, 0.2, 0.0, 0.0)}


@pytest.mark.parametrize("position", [0, 1])
@pytest.mark.parametrize("name", sorted(MAP_PARAMETERS))
def test_a_map_refuses_a_configuration_that_sets_a_mapped_parameter(name, position):
    other = next(n for n in sorted(MAP_PARAMETERS) if n != name)
    config = _set(RunConfig(), name, OWN_VALUES[name])
    names = (name, other) if position == 0 else (other, name)
    with pytest.raises(BadInput) as caught:
        check_map(config, *names)
    assert MAP_OPTIONS[name] in str(caught.value) and name in str(caught.value)
    check_map(RunConfig(), *names)  # the default configuration is taken


def test_a_hand_eye_angle_map_keeps_the_other_components_of_the_hand_eye_row():
    config = _set(RunConfig(), "hand_eye_angle", (0.3, 0.0, 0.01, 0.0, 0.02, 0.0))
    check_map(config, "hand_eye_angle", "gain")
    assert configure(config, "hand_eye_angle", 0.5).faults.hand_eye == (0.3, 0.0, 0.01, 0.5, 0.02, 0.0)


@pytest.mark.parametrize("option, value, mapped", [
    ("--gain", "0.8", "gain"), ("--depth-scale", "1.5", "depth_scale"), ("--focal-scale", "1.2", "focal_scale"),
    ("--latency", "2", "latency_steps"), ("--pixel-noise", "0.5", "pixel_noise_px"),
    ("--hand-eye", "0,0,0,0.2,0,0", "hand_eye_angle"),
])
def test_report_map_refuses_an_option_the_map_overrides_before_any_cell(tmp_path, capsys, monkeypatch, option,
                                                                        value, mapped):
    import drakevs.stability_map
    monkeypatch.setattr(drakevs.stability_map, "evaluate_cell", lambda *a, **k: pytest.fail("a cell ran"))
    other = "gain" if mapped != "gain" else "depth_scale"
    out = tmp_path / "out"
    code = main(["report", "--task", "seed2", "--method", "ibvs", "--duration", "0.3", "--map", mapped, other,
                 option, value, "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == EXIT_BAD_INPUT and len(err) == 1, err
    assert option in err[0] and mapped in err[0], err
    assert not out.exists()
