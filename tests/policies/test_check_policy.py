"""check_policy: the protocol's conformance check, for plain and learning policies."""

from __future__ import annotations

import itertools
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from crnsim.policies import (
    BasePolicy,
    PolicyError,
    check_policy,
    make_policy,
)
from crnsim.policies.base import misspelled_hooks
from tests.policies import user_policies


class First(BasePolicy):
    def select(self, view, rng):
        return np.arange(view.capacity)


class Observ(First):
    def observ(self, reports):  # a misspelled observe: would never be called
        pass


class Rest(First):
    def rest(self):
        pass


class CapitalSelect:
    def Select(self, view, rng):  # the mistake under test
        return np.arange(view.capacity)


class WithHelper(First):
    def index(self, t):  # a public helper that is no hook: fine
        return t


class ObserveTakesNothing:
    def select(self, view, rng):
        return np.arange(view.capacity)

    def observe(self):
        pass


_global = itertools.count()


class HiddenState(BasePolicy):
    """Its state lives outside the object: a deep copy answers differently."""

    def select(self, view, rng):
        return np.roll(np.arange(view.n_nodes), next(_global))[: view.capacity]


class ForgetsNothing(BasePolicy):
    """reset() keeps what was learned."""

    def __init__(self) -> None:
        self.counts_ = np.zeros(0, dtype=np.intp)

    def select(self, view, rng):
        if self.counts_.size != view.n_nodes:
            self.counts_ = np.zeros(view.n_nodes, dtype=np.intp)
        return np.argsort(self.counts_, kind="stable")[: view.capacity]

    def observe(self, reports):
        self.counts_[reports.selected] += 1


class ReturnsItsState(BasePolicy):
    """Returns its own array, which observe then changes."""

    def reset(self):
        self.order_ = None

    def select(self, view, rng):
        if self.order_ is None or self.order_.size != view.n_nodes:
            self.order_ = np.arange(view.n_nodes)
        return self.order_[: view.capacity]

    def observe(self, reports):
        self.order_[:] = np.roll(self.order_, 1)


class TooMany(BasePolicy):
    def select(self, view, rng):
        return np.arange(view.n_nodes + 1)


@pytest.mark.parametrize(
    ("policy", "needle"),
    [
        (Observ(), r"Observ\.observ looks like a misspelled 'observe'"),
        (Rest(), r"Rest\.rest looks like a misspelled 'reset'"),
        (CapitalSelect(), "CapitalSelect has no select"),
        (ObserveTakesNothing(), r"observe must be a method observe\(reports\)"),
        (HiddenState(), "not deterministic"),
        (ForgetsNothing(), r"after reset\(\)"),
        (ReturnsItsState(), "observe changed the array select returned"),
        (TooMany(), "expected capacity"),
    ],
)
def test_a_nonconforming_policy_is_reported(policy: object, needle: str) -> None:
    with pytest.raises(PolicyError, match=needle):
        check_policy(policy)


def test_misspelled_hooks_only_near_misses() -> None:
    assert misspelled_hooks(Observ()) == [("observ", "observe")]
    assert misspelled_hooks(CapitalSelect()) == [("Select", "select")]
    assert misspelled_hooks(WithHelper()) == []
    assert misspelled_hooks(make_policy("ucb")) == []  # UCB.index, validate, get_params


@pytest.mark.parametrize(
    "policy",
    [
        WithHelper(),
        user_policies.FirstAvailable(skip=1),
        user_policies.LeastPolled(),
        user_policies.LeastPolledNoReset(),
        *(make_policy(name) for name in ("aoi", "ucb", "random", "round-robin", "full")),
        make_policy("ucb", c=2.0, reward="mean"),
    ],
    ids=type,
)
def test_conforming_policies_pass(policy: object) -> None:
    check_policy(policy, n_views=24, seed=3)


def test_a_learning_policy_is_checked_after_observing() -> None:
    """LeastPolled answers differently once it has observed: the check sees later periods."""
    seen = []

    class Recording(user_policies.LeastPolled):
        def select(self, view, rng):
            out = super().select(view, rng)
            seen.append((view.t, out.tolist()))
            return out

    check_policy(Recording(), n_views=8)
    assert {t for t, _ in seen} == {1, 2, 3, 4}
    assert len({tuple(s) for t, s in seen if t > 1}) > 1


def test_base_policy_hooks_are_no_ops_and_select_is_required() -> None:
    policy = First()
    assert policy.reset() is None and policy.observe(None) is None  # type: ignore[arg-type]
    assert policy.validate() is None and policy.get_params() == {}

    class NoSelect(BasePolicy):
        pass

    with pytest.raises(TypeError, match="abstract"):
        NoSelect()  # type: ignore[abstract]


@pytest.mark.slow
def test_policy_error_is_raised_under_python_dash_O(tmp_path) -> None:
    script = tmp_path / "check.py"
    script.write_text(
        textwrap.dedent(
            """
            import sys
            import numpy as np
            from crnsim.policies import PolicyError, check_policy

            assert False, "assert statements are stripped under -O"

            class Bad:
                def select(self, view, rng):
                    return np.zeros(view.capacity + 1, dtype=int)

            class Observ:
                def select(self, view, rng):
                    return np.arange(view.capacity)
                def observ(self, reports):
                    pass

            for policy in (Bad(), Observ()):
                try:
                    check_policy(policy)
                except PolicyError as exc:
                    print("caught:", exc)
                else:
                    sys.exit("not caught")
            """
        )
    )
    res = subprocess.run(
        [sys.executable, "-O", str(script)], capture_output=True, text=True, check=False
    )
    assert res.returncode == 0, res.stderr
    lines = res.stdout.splitlines()
    assert len(lines) == 2
    assert "expected capacity" in lines[0]
    assert "misspelled 'observe'" in lines[1]


def test_active_hook_skips_the_inherited_no_ops() -> None:
    from crnsim.policies.base import active_hook

    assert active_hook(First(), "observe") is None and active_hook(First(), "reset") is None
    learner = user_policies.LeastPolled()
    assert active_hook(learner, "observe") == learner.observe
    assert active_hook(learner, "reset") == learner.reset
    plain = user_policies.LeastPolledNoReset()
    assert active_hook(plain, "observe") == plain.observe
    assert active_hook(plain, "reset") is None
