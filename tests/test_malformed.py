"""A corpus of malformed inputs, generated here from real files: each command must end with one line
``hsn-sim: error: ...`` that says what is wrong, a non-zero exit, no traceback, and nothing written to
the cache (which holds one good import throughout)."""

from __future__ import annotations

import io
import json
import re
import zipfile
from pathlib import Path

import numpy as np
import pytest

from hsn_sim.cli import main
from hsn_sim.data.dataset import Dataset

BANDAI = "bandai-namco-1/data/dataset-1_bow_active_001.bvh"
DEEPMIMIC = "deepmimic/motions/humanoid3d_backflip.txt"


def tree(folder: Path) -> dict:
    """Every path under a folder (links too) with its size and modification time; the import lock, which
    every import takes, aside."""
    out = {}
    for p in sorted(folder.rglob("*")):
        if p.name == ".lock":
            continue
        st = p.lstat()
        out[str(p.relative_to(folder))] = (st.st_size, st.st_mtime_ns)
    return out


def bvh_rows(text: str) -> tuple[list[str], int]:
    lines = text.splitlines()
    return lines, next(i for i, ln in enumerate(lines) if ln.strip() == "MOTION")


def bvh(mocap: Path, edit) -> str:
    lines, m = bvh_rows((mocap / BANDAI).read_text())
    edit(lines, m)
    return "\n".join(lines) + "\n"


def set_value(row: int, col: int, value: str):
    def edit(lines, m):
        values = lines[m + 3 + row].split()
        values[col] = value
        lines[m + 3 + row] = " ".join(values)

    return edit


def set_line(offset: int, text: str):
    def edit(lines, m):
        lines[m + offset] = text

    return edit


def repeat_channels(lines, m):
    k = [i for i, ln in enumerate(lines) if "CHANNELS" in ln][1]
    lines[k] = lines[k].split("CHANNELS")[0] + "CHANNELS 6 Xposition Yposition Zposition Zrotation Zrotation Yrotation"


def long_clip(lines, m):
    rows = lines[m + 3 :]
    lines[m + 1] = f"Frames: {len(rows) * 40}"
    lines[m + 2] = "Frame Time: 1.0"
    lines[m + 3 :] = rows * 40


def deepmimic(mocap: Path, edit) -> str:
    clip = json.loads((mocap / DEEPMIMIC).read_text())
    edit(clip["Frames"], clip)
    return json.dumps(clip).replace("Infinity", "1e999")


def frame_value(frame: int, col: int, value: float):
    def edit(frames, clip):
        frames[frame][col] = value

    return edit


def zero_quaternion(frames, clip):
    frames[3][4:8] = [0.0, 0.0, 0.0, 0.0]


def all_durations(value: float):
    def edit(frames, clip):
        for f in frames:
            f[0] = value

    return edit


def zip_bomb(path: Path) -> None:
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        with zf.open("bomb.bvh", "w", force_zip64=True) as f:
            block = b"0 " * (1 << 20)
            for _ in range(66):  # 132 MB of text, a few hundred kB compressed
                f.write(block)


def motion_npz(path: Path, positions: np.ndarray) -> None:
    """A motion file as Motion.save writes it, with any positions (Motion itself refuses NaN)."""
    from hsn_sim.motion import Motion

    Motion(np.zeros((len(positions), 21, 3)), 30.0).save(path)
    with np.load(path) as f:
        arrays = {k: f[k] for k in f.files}
    np.savez(path, **{**arrays, "positions": positions})


# (id, files to write {name: bytes | str | callable(path)}, command (with {dir} and {cache}), expected message)
def corpus(mocap: Path) -> list[tuple]:
    b = lambda edit: bvh(mocap, edit)  # noqa: E731
    d = lambda edit: deepmimic(mocap, edit)  # noqa: E731
    imp = ["data", "import", "{dir}/m.bvh", "--cache", "{cache}", "--name", "new"]
    imp_dm = [
        "data",
        "import",
        "{dir}/m.txt",
        "--cache",
        "{cache}",
        "--name",
        "new",
        "--character",
        str(mocap / "deepmimic/humanoid3d.txt"),
    ]
    good = (mocap / BANDAI).read_text()
    cases = [
        ("bvh-root-1e30", {"m.bvh": b(set_value(5, 0, "1e30"))}, imp, "implausibly far from the origin"),
        ("bvh-root-1e41", {"m.bvh": b(set_value(5, 1, "1e41"))}, imp, "implausibly far from the origin"),
        ("bvh-root-600m", {"m.bvh": b(set_value(5, 0, "60000"))}, imp, "beyond the 500 m"),
        ("bvh-root-1e300", {"m.bvh": b(set_value(0, 2, "1e300"))}, imp, "implausibly far"),
        ("bvh-rotation-1e30", {"m.bvh": b(set_value(5, 4, "1e30"))}, imp, "rotation of 1e+30 degrees"),
        ("bvh-rotation-1e6", {"m.bvh": b(set_value(2, 10, "1e6"))}, imp, "degrees is implausible"),
        ("bvh-nan", {"m.bvh": b(set_value(3, 7, "nan"))}, imp, "NaN or infinite value"),
        ("bvh-inf", {"m.bvh": b(set_value(3, 7, "inf"))}, imp, "NaN or infinite value"),
        ("bvh-frame-time-10", {"m.bvh": b(set_line(2, "Frame Time: 10"))}, imp, "0.1 fps is outside 1-1000 fps"),
        ("bvh-frame-time-1e-9", {"m.bvh": b(set_line(2, "Frame Time: 1e-9"))}, imp, "fps is outside 1-1000 fps"),
        ("bvh-frame-time-0", {"m.bvh": b(set_line(2, "Frame Time: 0"))}, imp, "'Frame Time:' must be positive"),
        ("bvh-frame-time-negative", {"m.bvh": b(set_line(2, "Frame Time: -0.03"))}, imp, "must be positive"),
        ("bvh-frame-time-nan", {"m.bvh": b(set_line(2, "Frame Time: nan"))}, imp, "must be positive"),
        ("bvh-frame-time-text", {"m.bvh": b(set_line(2, "Frame Time: fast"))}, imp, "'Frame Time:' is not a number"),
        ("bvh-frames-0", {"m.bvh": b(set_line(1, "Frames: 0"))}, imp, "'Frames:' must be positive"),
        ("bvh-frames-negative", {"m.bvh": b(set_line(1, "Frames: -5"))}, imp, "'Frames:' must be positive"),
        ("bvh-frames-text", {"m.bvh": b(set_line(1, "Frames: many"))}, imp, "'Frames:' is not an integer"),
        ("bvh-frames-too-many", {"m.bvh": b(set_line(1, "Frames: 99999"))}, imp, "frame rows but 'Frames:' says 99999"),
        (
            "bvh-repeated-channels",
            {"m.bvh": b(repeat_channels)},
            imp,
            "repeated channel in Xposition Yposition Zposition Zrotation Zrotation",
        ),
        ("bvh-unknown-channel", {"m.bvh": good.replace("Xrotation", "Wrotation", 1)}, imp, "unknown channel 'Wrotation'"),
        ("bvh-truncated", {"m.bvh": good[: len(good) // 2]}, imp, "frame rows but 'Frames:' says"),
        ("bvh-non-numeric", {"m.bvh": b(set_value(4, 3, "abc"))}, imp, "non-numeric value 'abc'"),
        (
            "bvh-short-row",
            {"m.bvh": b(lambda lines, m: lines.__setitem__(m + 6, " ".join(lines[m + 6].split()[:-1])))},
            imp,
            "values, expected",
        ),
        ("bvh-too-long", {"m.bvh": b(long_clip)}, imp, "the limit is 1800 s"),
        ("bvh-unbalanced", {"m.bvh": good.replace("MOTION", "}\nMOTION", 1)}, imp, "unbalanced '}'"),
        ("bvh-empty", {"m.bvh": ""}, imp, "neither a motion file"),
        ("bvh-garbage", {"m.bvh": bytes(range(256)) * 8}, imp, "neither a motion file"),
        ("bvh-no-hierarchy", {"m.bvh": good.replace("HIERARCHY", "", 1)}, imp, "neither a motion file"),
        ("fps-nan", {"m.bvh": good}, [*imp, "--fps", "nan"], "--fps nan is outside 1-1000 fps"),
        ("fps-inf", {"m.bvh": good}, [*imp, "--fps", "inf"], "--fps inf is outside"),
        ("fps-0", {"m.bvh": good}, [*imp, "--fps", "0"], "--fps 0 is outside"),
        ("fps-negative", {"m.bvh": good}, [*imp, "--fps=-30"], "--fps -30 is outside"),
        ("fps-1e-6", {"m.bvh": good}, [*imp, "--fps=1e-6"], "is outside 1-1000 fps"),
        ("fps-5000", {"m.bvh": good}, [*imp, "--fps", "5000"], "--fps 5000 is outside"),
        ("dm-root-1e30", {"m.txt": d(frame_value(2, 1, 1e30))}, imp_dm, "implausibly far from the origin"),
        ("dm-root-600m", {"m.txt": d(frame_value(2, 3, 600.0))}, imp_dm, "beyond the 500 m"),
        ("dm-quaternion-1e30", {"m.txt": d(frame_value(2, 4, 1e30))}, imp_dm, "overflowing norm"),
        ("dm-zero-quaternion", {"m.txt": d(zero_quaternion)}, imp_dm, "has no rotation"),
        ("dm-revolute-1e30", {"m.txt": d(frame_value(1, 20, 1e30))}, imp_dm, "degrees is implausible"),
        ("dm-infinite", {"m.txt": d(frame_value(1, 9, float("inf")))}, imp_dm, "NaN or infinite value"),
        ("dm-duration-0", {"m.txt": d(all_durations(0.0))}, imp_dm, "frame duration must be positive"),
        ("dm-duration-10", {"m.txt": d(all_durations(10.0))}, imp_dm, "0.1 fps is outside"),
        ("dm-duration-1e-9", {"m.txt": d(all_durations(1e-9))}, imp_dm, "fps is outside 1-1000 fps"),
        ("dm-truncated-json", {"m.txt": d(lambda f, c: None)[:-40]}, imp_dm, "invalid JSON"),
        ("dm-short-row", {"m.txt": d(lambda f, c: f[4].pop())}, imp_dm, "row has"),
        ("dm-no-frames", {"m.txt": '{"Loop": "wrap", "Frames": []}'}, imp_dm, "no 'Frames'"),
        ("zip-bomb", {"m.zip": zip_bomb}, ["data", "import", "{dir}/m.zip", "--cache", "{cache}"], "larger than the 128 MB"),
        (
            "zip-truncated",
            {"m.zip": lambda p: p.write_bytes(_zip_of(good)[:300])},
            ["data", "import", "{dir}/m.zip", "--cache", "{cache}"],
            "corrupt archive",
        ),
        (
            "tar-corrupt",
            {"m.tar.gz": b"\x1f\x8b\x08\x00" + b"\x00garbage" * 50},
            ["data", "import", "{dir}/m.tar.gz", "--cache", "{cache}"],
            "corrupt archive",
        ),
        ("name-escape", {"m.bvh": good}, [*imp[:-1], "../../escaped"], "is not a plain folder name"),
        ("name-absolute", {"m.bvh": good}, [*imp[:-1], "/tmp/hsn_sim_absolute"], "is not a plain folder name"),
        ("name-hidden", {"m.bvh": good}, [*imp[:-1], ".store"], "is not a plain folder name"),
        ("name-empty", {"m.bvh": good}, [*imp[:-1], ""], "is not a plain folder name"),
        (
            "cache-is-a-file",
            {"m.bvh": good, "file": "x"},
            ["data", "import", "{dir}/m.bvh", "--cache", "{dir}/file"],
            "is a file, not a cache folder",
        ),
        ("info-cache-is-a-file", {"file": "x"}, ["data", "info", "--cache", "{dir}/file"], "is a file, not a cache folder"),
        (
            "import-empty-folder",
            {"empty/.keep": ""},
            ["data", "import", "{dir}/empty", "--cache", "{cache}", "--name", "good"],
            "no motion imported",
        ),
        (
            "import-readme-only",
            {"docs/README.md": "hello"},
            ["data", "import", "{dir}/docs", "--cache", "{cache}", "--name", "good"],
            "import 'good' already in the cache is kept",
        ),
        (
            "import-duplicate",
            {"again/m.bvh": good},
            ["data", "import", "{dir}/again", "--cache", "{cache}", "--name", "other"],
            "already in the cache: not imported twice",
        ),
        ("import-missing", {}, ["data", "import", "{dir}/nothing", "--cache", "{cache}"], "no such file or folder"),
        (
            "play-corrupt-npz",
            {"m.npz": b"PK\x03\x04 not really a zip"},
            ["play", "{dir}/m.npz", "--video", "{dir}/o.mp4"],
            "not a hsn_sim motion file",
        ),
        (
            "play-motion-1e30",
            {"m.npz": lambda p: motion_npz(p, np.full((10, 21, 3), 1e30))},
            ["play", "{dir}/m.npz", "--video", "{dir}/o.mp4"],
            "beyond 500 m",
        ),
        (
            "play-motion-nan",
            {"m.npz": lambda p: motion_npz(p, np.full((10, 21, 3), np.nan))},
            ["play", "{dir}/m.npz", "--video", "{dir}/o.mp4"],
            "not finite",
        ),
        ("play-size-0x0", {"m.bvh": good}, ["play", "{dir}/m.bvh", "--video", "{dir}/o.mp4", "--size", "0x0"], "--size '0x0'"),
        (
            "play-size-text",
            {"m.bvh": good},
            ["play", "{dir}/m.bvh", "--video", "{dir}/o.mp4", "--size", "big"],
            "is not WIDTHxHEIGHT",
        ),
        ("play-missing", {}, ["play", "{dir}/none.bvh", "--video", "{dir}/o.mp4"], "no such file"),
        (
            "style-window-beyond",
            {},
            ["style", "--content", "{clip}@0:99999", "--style", "{clip}@0:120", "-o", "{dir}/o.npz", "--cache", "{cache}"],
            "give 0 <= START < STOP",
        ),
        (
            "style-window-reversed",
            {},
            ["style", "--content", "{clip}@50:10", "--style", "{clip}@0:120", "-o", "{dir}/o.npz", "--cache", "{cache}"],
            "give 0 <= START < STOP",
        ),
        (
            "style-one-frame",
            {"one.npz": lambda p: motion_npz(p, np.zeros((1, 21, 3)))},
            ["style", "--content", "{dir}/one.npz", "--style", "{clip}@0:120", "-o", "{dir}/o.npz", "--cache", "{cache}"],
            "style transfer needs 2 or more",
        ),
        (
            "generate-goal-1e9",
            {},
            ["generate", "--goal", "1e9,0", "-o", "{dir}/o.npz", "--cache", "{cache}"],
            "the limit is 50 m",
        ),
        (
            "generate-goal-1e4",
            {},
            ["generate", "--goal", "1e4,0", "-o", "{dir}/o.npz", "--cache", "{cache}"],
            "the limit is 50 m",
        ),
        ("generate-goal-nan", {}, ["generate", "--goal", "nan,0", "-o", "{dir}/o.npz", "--cache", "{cache}"], "is not finite"),
        (
            "eval-style-no-labels",
            {},
            ["eval", "style", "policies/style/model.pt", "--cache", "{cache}"],
            "style evaluation needs two or more",
        ),
    ]
    import torch

    if not torch.cuda.is_available():
        cases.append(
            (
                "generate-cuda",
                {},
                ["generate", "--goal", "2,0", "--device", "cuda", "-o", "{dir}/o.npz", "--cache", "{cache}"],
                "sees no CUDA GPU",
            )
        )
    return cases


def _zip_of(text: str) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("m.bvh", text)
    return buf.getvalue()


@pytest.fixture(scope="module")
def good_cache(mocap, tmp_path_factory):
    cache = tmp_path_factory.mktemp("corpus_cache")
    assert main(["data", "import", str(mocap / BANDAI), "--cache", str(cache), "--name", "good"]) == 0
    return cache


N_CASES = 73  # the corpus's length, so that every case is run (one more: raise it)


def test_corpus_is_large_enough(mocap):
    import torch

    assert len(corpus(mocap)) == N_CASES - torch.cuda.is_available() >= 60


@pytest.mark.parametrize("case", range(N_CASES))
def test_malformed_input_is_refused_in_one_line(case, mocap, good_cache, tmp_path, capsys):
    cases = corpus(mocap)
    if case >= len(cases):
        pytest.skip("no such case on this machine")
    name, files, command, expected = cases[case]
    for rel, content in files.items():
        path = tmp_path / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        if callable(content):
            content(path)
        elif isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content)
    clip = Dataset.load(good_cache).clips[0].id
    argv = [a.format(dir=tmp_path, cache=good_cache, clip=clip) for a in command]
    before, around = tree(good_cache), tree(tmp_path.parent)
    capsys.readouterr()
    rc = main(argv)
    out, err = capsys.readouterr()
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc != 0, f"{name}: accepted ({out[-300:]})"
    assert "Traceback" not in out + err
    assert lines and lines[-1].startswith("hsn-sim: error: "), f"{name}: {err!r}"
    assert expected in lines[-1], f"{name}: {lines[-1]!r}"
    assert tree(good_cache) == before, f"{name}: the cache changed"
    assert not [p for p in set(tree(tmp_path.parent)) - set(around) if "escaped" in p or "absolute" in p]
    assert not Path("/tmp/hsn_sim_absolute").exists() and not (good_cache.parent.parent / "escaped").exists()
    assert [c.id for c in Dataset.load(good_cache).clips] == [clip]  # the good import is still whole


def test_a_refused_file_names_its_line_joint_and_value(mocap, tmp_path):
    from hsn_sim.io.bvh import read_bvh
    from hsn_sim.io.source import MotionFileError

    path = tmp_path / "m.bvh"
    path.write_text(bvh(mocap, set_value(5, 4, "1e30")))
    lines, m = bvh_rows(path.read_text())
    with pytest.raises(MotionFileError) as err:
        read_bvh(path)
    assert err.value.line == m + 9 and err.value.frame == 5 and err.value.joint
    assert re.search(rf"m\.bvh:{err.value.line}: rotation of 1e\+30 degrees .*frame 5, joint '{err.value.joint}'", str(err.value))
