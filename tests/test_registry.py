"""The one registry class (hqp_bench.registry): order, one entry per name, sealing; and the
registries of the package are instances of it."""

from __future__ import annotations

import pytest

from hqp_bench.registry import Registry


class A: ...


class B: ...


def test_entries_keep_registration_order_and_read_like_a_mapping():
    reg: Registry[type] = Registry("thing")
    assert reg.register("b", B) is B and reg.register("a", A) is A
    assert list(reg) == ["b", "a"] and reg.names() == ("b", "a") and len(reg) == 2
    assert reg["a"] is A and "b" in reg and "c" not in reg and reg.get("c") is None
    assert dict(reg) == {"b": B, "a": A} and list(reg.values()) == [B, A]
    reg.unregister("b")
    assert list(reg) == ["a"]
    with pytest.raises(KeyError):
        reg.unregister("b")


def test_a_name_is_taken_once_but_the_same_entry_may_come_again():
    reg: Registry[type] = Registry("thing")
    reg.register("a", A)
    reg.register("a", A)  # (a module imported twice)
    with pytest.raises(ValueError, match=r"^thing 'a' is registered twice \(A and B\)$"):
        reg.register("a", B)
    assert reg["a"] is A


def test_a_sealed_registry_refuses_new_entries_and_says_why():
    reg: Registry[type] = Registry("thing")
    reg.register("a", A)
    assert not reg.sealed
    reg.seal("the schema was assembled")
    reg.seal("a second reason")  # the first one stays
    assert reg.sealed
    with pytest.raises(RuntimeError, match=r"^thing 'b' registered after the schema was assembled$"):
        reg.register("b", B)
    assert list(reg) == ["a"]


def test_the_package_registries_are_registries():
    from hqp_bench.limits.avoidance import AVOIDANCE_KINDS
    from hqp_bench.qp.backends import BACKENDS
    from hqp_bench.signals.registry import SIGNALS
    from hqp_bench.tasks.registry import TASK_TYPES
    from hqp_bench.trajectory import TRAJECTORY_KINDS

    for reg, what in ((TASK_TYPES, "task type"), (TRAJECTORY_KINDS, "trajectory kind"),
                      (AVOIDANCE_KINDS, "avoidance kind"), (SIGNALS, "signal"),
                      (BACKENDS, "QP backend")):
        assert isinstance(reg, Registry) and reg.what == what and len(reg) > 0
    # the schema read the spec registries whole: they are sealed, the signals are not
    import hqp_bench.scenario.schema  # noqa: F401

    assert TRAJECTORY_KINDS.sealed and AVOIDANCE_KINDS.sealed and not SIGNALS.sealed
