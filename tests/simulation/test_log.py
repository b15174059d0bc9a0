"""Run logs: saved atomically with their provenance, and read back only when they are sound."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from coop_qp.api import run
from coop_qp.exceptions import RunLogError
from coop_qp.simulation.log import RunLog


@pytest.fixture(scope="module")
def saved(tmp_path_factory) -> tuple[RunLog, Path]:
    log = run("two_panda_box", duration=0.05).log
    path = log.save(tmp_path_factory.mktemp("log") / "run.npz")
    return log, path


def _rewrite(src: Path, dst: Path, **changes: object) -> Path:
    """A copy of the npz at ``src`` with arrays replaced (a value of None drops the key)."""
    with np.load(src) as z:
        arrays = {k: z[k] for k in z.files}
    for k, v in changes.items():
        if v is None:
            arrays.pop(k)
        else:
            arrays[k] = v  # type: ignore[assignment]
    np.savez(dst, **arrays)  # type: ignore[arg-type]
    return dst


def test_round_trip_with_provenance(saved):
    """A saved log reads back equal, with the task file text, parameters, dt and version."""
    log, path = saved
    back = RunLog.load(path)
    np.testing.assert_array_equal(back.q[0], log.q[0])
    np.testing.assert_array_equal(back.arms[1].position_lower, log.arms[1].position_lower)
    prov = back.provenance
    assert prov["task_file_text"].startswith('name = "two_panda_box"')
    assert prov["controller_params"]["kp"] == 400.0
    assert prov["allocator"] == "alpha"
    assert prov["dt"] == 0.001 and prov["duration"] == 0.05
    assert prov["coop_qp_version"] and prov["created_utc"].endswith("+00:00")


def test_corrupt_logs_are_named(saved, tmp_path):
    """Every kind of bad file raises RunLogError naming the file and the problem."""
    _, good = saved
    data = good.read_bytes()
    cases: dict[str, tuple[Path, str]] = {}

    def case(name: str, content: bytes, message: str) -> None:
        p = tmp_path / f"{name}.npz"
        p.write_bytes(content)
        cases[name] = (p, message)

    case("truncated", data[: len(data) // 3], "cannot be read")
    flipped = bytearray(data)
    flipped[len(data) // 2] ^= 0xFF
    case("flipped", bytes(flipped), "cannot be read")
    case("empty", b"", "cannot be read (EOFError")
    case("text", b"hello\n", "cannot be read")
    np.savez(tmp_path / "other.npz", a=np.zeros(3))
    cases["other"] = (tmp_path / "other.npz", "lacks the array 'header'")
    cases["missing"] = (
        _rewrite(good, tmp_path / "missing.npz", arm0_qd=None),
        "lacks the array 'arm0_qd'",
    )
    with np.load(good) as z:
        q, pose, t, header = z["arm0_q"], z["object_pose"].copy(), z["t"], str(z["header"])
    cases["shape"] = (
        _rewrite(good, tmp_path / "shape.npz", arm0_q=q[:, :3]),
        "'arm0_q' has shape (50, 3), expected (50, 7).",
    )
    pose[3, 0, 0] = np.nan
    cases["nan"] = (
        _rewrite(good, tmp_path / "nan.npz", object_pose=pose),
        "'object_pose' holds non-finite values (NaN or inf).",
    )
    bent = pose.copy()
    bent[3] = np.eye(4)
    bent[3, 0, 0] = 2.0
    cases["bent"] = (
        _rewrite(good, tmp_path / "bent.npz", object_pose=bent),
        "'object_pose' holds matrices that are not rigid transforms",
    )
    cases["zero"] = (
        _rewrite(good, tmp_path / "zero.npz", t=t[:0]),
        "has no ticks (the run stopped before its first one: ok).",
    )
    cases["header"] = (
        _rewrite(good, tmp_path / "header.npz", header=np.array("{not json")),
        "cannot be read (JSONDecodeError",
    )
    bad_header = json.loads(header)
    del bad_header["arms"]
    cases["no_arms"] = (
        _rewrite(good, tmp_path / "no_arms.npz", header=np.array(json.dumps(bad_header))),
        "its header lacks 'arms' or has a NoneType.",
    )
    (tmp_path / "folder.npz").mkdir()
    cases["folder"] = (tmp_path / "folder.npz", "is a folder, not a run log (.npz) file.")
    cases["absent"] = (tmp_path / "absent.npz", "no such file.")
    for name, (path, message) in cases.items():
        with pytest.raises(RunLogError) as info:
            RunLog.load(path)
        assert str(info.value).startswith(f"run log {path}: "), name
        assert message in str(info.value), (name, str(info.value))


def test_changed_robot_file_is_named(saved, tmp_path, monkeypatch):
    """A log whose robot file now has another number of joints cannot be rebuilt: says so."""
    _, good = saved
    robots = tmp_path / "robots"
    robots.mkdir()
    text = (Path(__file__).parents[2] / "robots" / "panda.toml").read_text()
    # Lock one more joint: the Panda of the log had 7, the file now makes 6.
    text = text.replace(
        "panda_finger_joint2 = 0.0 }", "panda_finger_joint2 = 0.0, panda_joint7 = 0.0 }"
    )
    text = text.replace(
        "home = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]",
        "home = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571]",
    )
    (robots / "panda.toml").write_text(text)
    monkeypatch.setenv("COOP_QP_ROBOT_PATH", str(robots))
    log = RunLog.load(good)
    with pytest.raises(RunLogError, match="has 7 joints in the log but robot 'panda'") as info:
        log.robots()
    assert "the robot file changed since the run was saved" in str(info.value)


def test_a_killed_save_leaves_the_old_file(saved, tmp_path):
    """Killing a process in the middle of a save leaves the previous log whole and no debris."""
    log, _ = saved
    target = tmp_path / "big.npz"
    old = log.save(target)
    before = old.read_bytes()
    script = (
        "import numpy as np, sys\n"
        "from coop_qp.simulation.log import RunLog\n"
        f"log = RunLog.load({str(target)!r})\n"
        "log.extra['noise'] = np.random.default_rng(0).normal(size=(log.ticks, 400000))\n"
        "print('saving', flush=True)\n"
        f"log.save({str(target)!r})\n"
    )
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[2])}
    proc = subprocess.Popen(
        [sys.executable, "-c", script], stdout=subprocess.PIPE, text=True, env=env
    )
    assert proc.stdout is not None and proc.stdout.readline() == "saving\n"
    deadline = time.monotonic() + 60
    while not list(tmp_path.glob(".big.npz.*.tmp")) and time.monotonic() < deadline:
        time.sleep(0.01)
    time.sleep(0.2)  # part of the 160 MB written
    assert proc.poll() is None and list(tmp_path.glob(".big.npz.*.tmp")), "not killed mid-save"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert target.read_bytes() == before
    RunLog.load(target)


def _with_extra(src: Path, dst: Path, extra: dict[str, np.ndarray]) -> Path:
    """A copy of the log at ``src`` whose header names the series ``extra`` too."""
    with np.load(src) as z:
        arrays = {k: z[k] for k in z.files}
    header = json.loads(str(arrays["header"][()]))
    header["extra"] = sorted(set(header["extra"]) | set(extra))
    arrays["header"] = np.array(json.dumps(header))
    arrays.update({f"extra_{k}": v for k, v in extra.items()})
    np.savez(dst, **arrays)  # type: ignore[arg-type]
    return dst


def test_a_header_claiming_a_huge_array_is_refused_before_reading_it(saved, tmp_path):
    """A small file whose .npy header claims 10^12 floats is a RunLogError, not a
    MemoryError (the claim is read before the array)."""
    import zipfile

    _, good = saved
    bad = tmp_path / "huge.npz"
    with zipfile.ZipFile(good) as zin, zipfile.ZipFile(bad, "w") as zout:
        for item in zin.namelist():
            data = zin.read(item)
            if item == "tick_time.npy":
                header = "{'descr': '<f8', 'fortran_order': False, 'shape': (1000000000000,), }"
                header = header.ljust(117) + "\n"
                data = b"\x93NUMPY\x01\x00" + len(header).to_bytes(2, "little") + header.encode()
            zout.writestr(item, data)
    assert bad.stat().st_size < 100_000  # the claim is 8 TB
    with pytest.raises(
        RunLogError, match=r"'tick_time' claims an array of shape \(1000000000000,\)"
    ):
        RunLog.load(bad)


def test_times_spanning_more_than_a_run_are_refused(saved, tmp_path):
    """A time vector ending at 1e9 s (a replay of 3e10 frames) is refused on load."""
    log, good = saved
    t = log.t.copy()
    t[-1] = 1e9
    with pytest.raises(RunLogError, match=r"its times 't' span 1e\+09 s over 50 ticks"):
        RunLog.load(_rewrite(good, tmp_path / "long.npz", t=t))


PAD_SERIES = [
    "contact_frame",
    "contact_normal_force",
    "contact_margin",
    "contact_points",
    "contact_slip_m",
    "contact_pyramid_friction",
]


@settings(
    max_examples=30,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(data=st.data())
def test_any_extra_arrays_are_refused_on_load_or_replayed(saved, tmp_path, data):
    """Fuzzed pad series (any shape, dtype, NaN and inf) in a log: either ``load`` refuses
    them with RunLogError, or the metrics and the HTML replay are computed from them."""
    from coop_qp.metrics import compute_metrics
    from coop_qp.visualization import write_html

    log, good = saved
    T, n = log.ticks, len(log.arms)
    extra = {}
    for key in data.draw(st.sets(st.sampled_from(PAD_SERIES), min_size=1)):
        natural = {"contact_frame": (T, n, 4, 4), "contact_points": (T, n, 2, 6)}.get(key, (T, n))
        shape = data.draw(
            st.one_of(
                st.just(natural),
                st.lists(st.integers(0, 5), min_size=0, max_size=4).map(tuple),
                st.just((T, n + 1, *natural[2:])),
                st.just((T + 1, *natural[1:])),
            )
        )
        fill = data.draw(st.sampled_from([0.0, 1.0, -1.0, np.nan, np.inf, 1e300]))
        dtype = data.draw(st.sampled_from([np.float64, np.int64, np.bool_, np.str_]))
        if dtype is np.int64 and not abs(fill) < 1e9:  # NaN, inf, 1e300 have no integer
            dtype = np.float64
        extra[key] = np.full(shape, fill if dtype is not np.str_ else "x").astype(dtype)
    path = _with_extra(good, tmp_path / "fuzz.npz", extra)
    try:
        back = RunLog.load(path)
    except RunLogError as exc:
        assert str(exc).startswith(f"run log {path}: ")
        return
    compute_metrics(back)
    write_html(back, tmp_path / "fuzz.html")


def test_the_path_that_computed_the_ticks_is_saved_and_old_logs_still_load(saved, tmp_path):
    """The compiled path, its refusal and the reference ticks read back as saved; a log saved
    before they were recorded loads with no path and says it was not recorded."""
    from coop_qp.simulation.log import PATH_NOT_RECORDED

    log, path = saved
    back = RunLog.load(path)
    assert (back.fast_path, back.fast_path_refusal, back.reference_ticks) == (
        log.fast_path,
        log.fast_path_refusal,
        log.reference_ticks,
    )
    declined = tmp_path / "declined.npz"
    log.fast_path, log.fast_path_refusal, log.reference_ticks = None, "allocator 'x'", 50
    try:
        log.save(declined)
    finally:
        log.fast_path, log.fast_path_refusal, log.reference_ticks = (
            back.fast_path,
            back.fast_path_refusal,
            back.reference_ticks,
        )
    again = RunLog.load(declined)
    assert (again.fast_path, again.fast_path_refusal, again.reference_ticks) == (
        None,
        "allocator 'x'",
        50,
    )
    with np.load(path) as z:
        header = json.loads(str(z["header"][()]))
    for key in ("fast_path", "fast_path_refusal", "reference_ticks"):
        header.pop(key)
    old = RunLog.load(_rewrite(path, tmp_path / "old.npz", header=np.array(json.dumps(header))))
    assert (old.fast_path, old.fast_path_refusal, old.reference_ticks) == (
        None,
        PATH_NOT_RECORDED,
        0,
    )
    from coop_qp.metrics import compute_metrics, format_summary

    assert "path not recorded" in format_summary(compute_metrics(old))
    header.update(fast_path="augmented_object", fast_path_refusal=None, reference_ticks=-1)
    bad = _rewrite(path, tmp_path / "bad.npz", header=np.array(json.dumps(header)))
    with pytest.raises(RunLogError, match="'reference_ticks' must be a count"):
        RunLog.load(bad)
