import pytest

from crnsim import ConfigError, Scenario


def test_defaults_are_the_paper_and_model():
    sc = Scenario()
    assert (sc.n_nodes, sc.capacity, sc.birth_rate, sc.retire_prob, sc.turn_prob) == (
        15,
        5,
        0.1,
        0.005,
        0.01,
    )
    assert (sc.observe_prob, sc.variance_shape, sc.variance_scale) == (0.2, 2.0, 1.0)
    assert (sc.alpha, sc.beta, sc.gamma, sc.update_prob) == (0.01, 1.0, -1.0, 0.25)
    assert (sc.flag_threshold, sc.flag_hold, sc.track_timeout) == (5.0, 10, 3)
    assert sc.mean_targets == 20.0
    assert sc.unobservable_floor == pytest.approx(20 * 0.8**15)


def test_frozen_and_replace_validates():
    sc = Scenario()
    with pytest.raises(Exception):  # noqa: B017 - pydantic's frozen error
        sc.capacity = 3  # type: ignore[misc]
    assert sc.replace(capacity=2).capacity == 2
    with pytest.raises(ConfigError, match="capacity"):
        sc.replace(capacity=0)


@pytest.mark.parametrize(
    ("kw", "field"),
    [
        ({"observe_prob": -0.1}, "observe_prob"),
        ({"update_prob": 1.1}, "update_prob"),
        ({"turn_prob": 2.0}, "turn_prob"),
        ({"retire_prob": 0.0}, "retire_prob"),
        ({"n_nodes": 0}, "n_nodes"),
        ({"capacity": 0}, "capacity"),
        ({"n_cpi": 0}, "n_cpi"),
        ({"speed_min": 6.0}, "speed_min"),
        ({"fusion": "median"}, "fusion"),
        ({"nonsense": 1}, "nonsense"),
        ({"region_size": float("inf")}, "region_size"),
    ],
)
def test_bad_fields_name_themselves(kw, field):
    with pytest.raises(ConfigError, match=field) as info:
        Scenario(**kw)
    assert "\n" not in str(info.value)


def test_every_field_documents_its_meaning():
    for name, info in Scenario.fields().items():
        assert info.description, name


def test_full_feedback():
    assert Scenario(capacity=15).full_feedback and not Scenario().full_feedback
    assert Scenario(capacity=40).n_selected == 15
