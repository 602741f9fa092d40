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


def test_cpu_flags_are_the_speed_flags_present_in_order(tmp_path, monkeypatch):
    cpuinfo = tmp_path / "cpuinfo"
    cpuinfo.write_text("processor\t: 0\nmodel name\t: Test CPU 9000\n"
                       "flags\t\t: fpu sse2 amx_int8 avx2 avx512_vnni avx lm\n\nprocessor\t: 1\n")
    monkeypatch.setattr(machine, "CPUINFO", cpuinfo)
    assert machine.cpu_flags() == ["avx", "avx2", "avx512_vnni", "amx_int8"]  # SPEED_FLAGS' order, the rest left out
    assert machine.cpu_model() == "Test CPU 9000"
    record = _common.provenance()["machine"]
    assert record["cpu_flags"] == ["avx", "avx2", "avx512_vnni", "amx_int8"] and record["cpu_model"] == "Test CPU 9000"
    monkeypatch.setattr(machine, "CPUINFO", tmp_path / "absent")
    assert machine.cpu_flags() == [] and machine.cpu_model() is None
