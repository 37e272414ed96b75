"""The defaults registry (usvfleet/config/defaults.py): every override is checked against its key's type."""

from __future__ import annotations

import math

import pytest

from usvfleet.config import defaults as D


@pytest.fixture(autouse=True)
def _registered():
    D.reset_defaults()
    yield
    D.reset_defaults()


def test_every_registered_value_passes_its_own_check():
    for key, value in D.DEFAULTS.items():
        assert D.validate_default(key, value) == value, key


def test_every_enumerated_key_is_registered_with_one_of_its_choices():
    for key, choices in D.CHOICES.items():
        assert D.get(key) in choices, key


@pytest.mark.parametrize("key, value", [
    ("fleet.receive", "fast"),  # not a choice
    ("communication.lt_stale", "OWN"),
    ("viz.live_stream", 1),
    ("communication.lt_request", 1),  # an int is not a bool
    ("communication.lt_request", "true"),
    ("fleet.lease_ms", 1.5),  # a float is not an int
    ("fleet.lease_ms", True),
    ("seed", -1),
    ("viz.nice", 20),  # outside -20..19
    ("trigger.tau_max_s", -1.0),
    ("trigger.tau_max_s", math.nan),
    ("trigger.tau_max_s", math.inf),
    ("trigger.tau_max_s", "3"),
    ("guidance.gain", (2.0,)),
    ("guidance.gain", (2.0, -1.0)),
    ("fleet.router", ""),
])
def test_an_invalid_value_is_refused_naming_the_key_and_changes_nothing(key, value):
    before = dict(D.DEFAULTS)
    with pytest.raises(D.InvalidDefaultError, match=key.replace(".", r"\.")):
        D.set_defaults(fleet__poll_s=0.5, **{key.replace(".", "__"): value})
    assert D.DEFAULTS == before  # the valid change given with it is not applied either


def test_valid_values_are_stored_in_the_registered_type():
    D.set_defaults(trigger__tau_max_s=2, guidance__gain=[1, 3], viz__nice=-5, fleet__receive="direct")
    assert D.get("trigger.tau_max_s") == 2.0 and isinstance(D.get("trigger.tau_max_s"), float)
    assert D.get("guidance.gain") == (1.0, 3.0)
    assert D.get("viz.nice") == -5 and D.get("fleet.receive") == "direct"
    assert D.overrides() == {"trigger.tau_max_s": 2.0, "guidance.gain": (1.0, 3.0), "viz.nice": -5,
                             "fleet.receive": "direct"}


def test_an_unknown_key_is_refused_with_the_closest_registered_one():
    with pytest.raises(D.InvalidDefaultError, match="did you mean 'communication.lt_request'"):
        D.set_defaults(communication__lt_requests=True)
