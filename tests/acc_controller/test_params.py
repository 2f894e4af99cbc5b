"""Settings from outside (YAML, JSON): the same named error for a wrong type, whichever
core runs (the compiled dataclasses check types before their own validation)."""

from __future__ import annotations

import pytest

from acc_controller.errors import ParameterError
from acc_controller.lead_filter import LeadFilterParams
from acc_controller.params import typed_settings
from acc_controller.supervisor import SupervisorParams


def test_typed_settings_convert_and_name_wrong_types() -> None:
    out = typed_settings(LeadFilterParams, {'gate_nis': 9, 'reinit_after_rejections': 4})
    assert out == {'gate_nis': 9.0, 'reinit_after_rejections': 4}
    assert isinstance(out['gate_nis'], float)
    assert LeadFilterParams(**out).gate_nis == 9.0
    for key, value in (('gate_nis', 'abc'), ('gate_nis', True), ('gate_nis', None),
                       ('reinit_after_rejections', True), ('reinit_after_rejections', 2.5)):
        with pytest.raises(ParameterError, match=f'{key} must be a'):
            typed_settings(LeadFilterParams, {key: value})
    with pytest.raises(ParameterError, match='emergency_brake must be a bool'):
        typed_settings(SupervisorParams, {'emergency_brake': 1})
    with pytest.raises(ParameterError, match="unknown setting 'nope'"):
        typed_settings(SupervisorParams, {'nope': 1.0})
