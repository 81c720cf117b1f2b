"""A campaign's number of calibration runs is the scenario's diagnosis.calibration_runs."""

from __future__ import annotations

import pytest

from fdi.campaign import load_campaign
from fdi.errors import ConfigError

SPEC = """
name = "knob"
scenario = "arm2dof-nominal"

[nominal]
runs = 1
"""


def test_the_old_calibration_table_names_its_replacement(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text(SPEC + "\n[calibration]\nruns = 4\n")
    with pytest.raises(ConfigError, match=r"diagnosis\.calibration_runs") as info:
        load_campaign(path)
    assert info.value.key == "calibration"
    path.write_text(SPEC + "\n[diagnosis]\ncalibration_runs = 3\n")
    assert load_campaign(path).diagnosis == {"calibration_runs": 3}
