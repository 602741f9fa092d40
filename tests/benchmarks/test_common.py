"""benchmarks/_common.py: the commit is read in a worktree too, and every record names the CPU's speed flags
(runtime/machine.py)."""

from __future__ import annotations

from mvoformer.runtime import machine

from benchmarks import _common


def test_the_commit_of_a_worktree_is_read_from_its_main_repository(tmp_path):
    main = tmp_path / "main" / ".git"
    (main / "refs" / "heads").mkdir(parents=True)
    (main / "refs" / "heads" / "topic").write_text("a" * 40 + "\n")
    gitdir = main / "worktrees" / "topic"
    gitdir.mkdir(parents=True)
    (gitdir / "HEAD").write_text("ref: refs/heads/topic\n")
    (gitdir / "commondir").write_text("../..\n")
    checkout = tmp_path / "topic"
    checkout.mkdir()
    (checkout / ".git").write_text(f"gitdir: {gitdir}\n")
    assert _common.git_commit(checkout) == "a" * 40


def test_cpu_flags_are_the_speed_flags_present_in_order():
    flags = machine.cpu_flags()
    assert flags == [f for f in machine.SPEED_FLAGS if f in flags]
    assert _common.provenance()["machine"]["cpu_flags"] == flags
