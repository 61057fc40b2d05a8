"""The paper's figures of activations and tracking that ``make run`` draws beside Figs. 7b-10b:
Fig. 3 (activation profiles of a transition), Fig. 5 (the avoidance activations against the
state that drives them) and Fig. 7c (the EE's y while the joint-limit task is inserted)."""

from __future__ import annotations

from typing import Callable

import numpy as np


def activation_figures(results: dict, plt, save: Callable) -> None:
    """Draw the figures whose runs are in ``results`` (label -> RunResult); ``save(fig, name)``
    writes one."""
    from hqp_bench.transition.profiles import PROFILES

    if "swap3" in results:  # Fig. 3: β1 falling, β2 rising, for each profile; swap3's β
        fig, ax = plt.subplots(2, 1, figsize=(7, 5))
        s = np.linspace(0.0, 1.0, 201)
        for name, f in PROFILES.items():
            up = np.array([f(float(x)) for x in s])
            line, = ax[0].plot(s, up, label=f"β2 ({name})")
            ax[0].plot(s, 1.0 - up, ls="--", color=line.get_color(), label=f"β1 ({name})")
        ax[0].set_xlabel("s = (t - t0) / duration")
        ax[0].set_ylabel("β")
        ax[0].legend(fontsize=7, ncol=2)
        tr = results["swap3"].trace
        for task in ("T1", "T2", "T3"):
            if task in tr.task_names:
                ax[1].plot(tr.t, tr.column(task), label=task)
        ax[1].set_xlabel("t (s)")
        ax[1].set_ylabel("β in swap3")
        ax[1].legend(fontsize=7)
        ax[1].set_title("a task's β in the blended cascade; one that departs its old place is at "
                        "full β in the new stack when the change ends (the vertical lines)",
                        fontsize=8)
        ax[0].set_title("Fig. 3: activation profiles (top), their use in swap3's transitions", fontsize=9)
        save(fig, "fig3_activation.png")
    if "joint_limit" in results or "singularity" in results:  # Fig. 5 (a), (b)
        fig, ax = plt.subplots(1, 2, figsize=(8, 3.4))
        if "joint_limit" in results:
            tr = results["joint_limit"].trace
            if "joint_limits" in tr.task_names:
                ax[0].plot(np.degrees(tr.q[:tr.n_ticks, 0]), tr.column("joint_limits")[:tr.n_ticks], ".",
                           ms=1.5)
                sl = tr.meta.get("soft_limits")
                if sl:  # the soft limit joint 1 is kept from
                    ax[0].axvline(np.degrees(sl["q_min"][0]), color="grey", ls=":", lw=0.8,
                                  label="soft limit")
                    ax[0].legend(fontsize=7)
        ax[0].set_xlabel("joint 1 (°)")
        ax[0].set_ylabel("β joint limit")
        ax[0].set_title("(a) joint limit", fontsize=9)
        if "singularity" in results:
            tr = results["singularity"].trace
            if "ee:singular" in tr.task_names:
                ax[1].plot(tr.manipulability[:tr.n_ticks], tr.column("ee:singular")[:tr.n_ticks], ".",
                           ms=1.5)
        ax[1].set_xlabel("manipulability w")
        ax[1].set_ylabel("β singular rows")
        ax[1].set_title("(b) singularity", fontsize=9)
        fig.suptitle("Fig. 5: activation parameters against the state that drives them", fontsize=9)
        save(fig, "fig5_activation.png")
    if "joint_limit" in results:  # Fig. 7c: desired and actual EE y, and the error
        fig, ax = plt.subplots(2, 1, figsize=(7, 4.6), sharex=True)
        tr = results["joint_limit"].trace
        ax[0].plot(tr.t, tr.ee_target[:, 1] * 100, "k--", label="desired y")
        runs = [("with transition", tr)]
        if "joint_limit-abrupt" in results:
            runs.append(("abrupt", results["joint_limit-abrupt"].trace))
        for name, t in runs:
            ax[0].plot(t.t, t.ee_pos[:, 1] * 100, alpha=0.8, label=f"actual y ({name})")
            err = np.abs(t.ee_pos[:, 1] - t.ee_target[:, 1]) * 1e3
            ax[1].semilogy(t.t, np.maximum(err, 1e-9), lw=0.8, label=name)
        ax[0].set_ylabel("EE y (cm)")
        ax[0].legend(fontsize=8)
        ax[1].set_ylabel("|y desired - y| (mm)")
        ax[1].set_xlabel("t (s)")
        ax[1].legend(fontsize=8)
        for a in ax:  # where the limit row comes in
            for t0 in [e.t for e in tr.events if e.kind == "task_inserted"][:1]:
                a.axvline(t0, color="grey", lw=0.6, ls=":")
        ax[0].set_title("Fig. 7c: EE tracking in y while the joint-limit task is inserted", fontsize=9)
        save(fig, "fig7c_joint_limit_ee.png")


__all__ = ["activation_figures"]
