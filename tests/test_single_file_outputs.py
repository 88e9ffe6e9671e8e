"""The rule for single-file outputs (epds.core.single_file): a command replaces only its own
unedited earlier output, never an input, a device, a pipe, a folder or a link, unless --force
says so for a user's plain file."""

from __future__ import annotations

import errno
import json
import os

import pytest

from epds.core.atomic import atomic_path, check_writable, write_json
from epds.core.errors import ConfigError
from epds.core.outputs import OutputFolder
from epds.core.single_file import LEDGER, MARKER, writing_as


def ledger(folder) -> dict:
    return json.loads((folder / LEDGER).read_text())["files"]


def test_a_rerun_replaces_its_own_output_and_the_ledger_follows(tmp_path):
    out = tmp_path / "result.json"
    with writing_as("epds city"):
        write_json(out, {"run": 1})
        first = ledger(tmp_path)["result.json"]
        write_json(out, {"run": 2})
    assert json.loads(out.read_text()) == {"run": 2}
    second = ledger(tmp_path)["result.json"]
    assert first["command"] == second["command"] == "epds city" and first["sha256"] != second["sha256"]


def test_a_users_file_is_refused_and_force_replaces_it(tmp_path):
    mine = tmp_path / "mine.csv"
    mine.write_text("my data\n")
    with writing_as("skysim replay-log"), pytest.raises(ConfigError, match="did not write it; give --force"):
        check_writable(mine)
    with writing_as("skysim replay-log"), pytest.raises(ConfigError, match="mine.csv exists"):
        write_json(mine, {})
    assert mine.read_text() == "my data\n" and not (tmp_path / LEDGER).exists()
    with writing_as("skysim replay-log", force=True):
        write_json(mine, {"a": 1})
    assert json.loads(mine.read_text()) == {"a": 1} and ledger(tmp_path)["mine.csv"]["command"] == "skysim replay-log"


def test_an_edited_output_or_another_commands_is_refused(tmp_path):
    out = tmp_path / "city.csv"
    with writing_as("epds city"):
        write_json(out, {"v": 1})
    with writing_as("skysim replay-log"), pytest.raises(ConfigError, match="written by epds city, not skysim"):
        check_writable(out)
    out.write_text(out.read_text() + " ")
    with writing_as("epds city"), pytest.raises(ConfigError, match="has changed since; give --force"):
        check_writable(out)


def test_an_input_is_never_replaced_even_with_force(tmp_path):
    log = tmp_path / "log.csv"
    log.write_text("time_s,vbat\n")
    (tmp_path / "logs").mkdir()
    inside = tmp_path / "logs" / "flight.csv"
    inside.write_text("t\n")
    with writing_as("skysim replay-log", force=True):
        with pytest.raises(ConfigError, match="is an input of this command"):
            check_writable(log, inputs=[log])
        with pytest.raises(ConfigError, match="is an input of this command"):
            check_writable(tmp_path / "." / "log.csv", inputs=[str(log)])
        with pytest.raises(ConfigError, match="inside .*logs, which is an input"):
            check_writable(inside, inputs=[tmp_path / "logs"])
        assert check_writable(tmp_path / "logs" / "new.json", inputs=[tmp_path / "logs"])
    os.link(log, tmp_path / "hard.csv")
    with pytest.raises(ConfigError, match="is an input"):
        check_writable(tmp_path / "hard.csv", inputs=[log])


def test_devices_pipes_folders_and_links_are_refused_by_name(tmp_path):
    fifo = tmp_path / "pipe.csv"
    os.mkfifo(fifo)
    target = tmp_path / "target.csv"
    target.write_text("kept\n")
    (tmp_path / "link.csv").symlink_to(target)
    (tmp_path / "dangling.csv").symlink_to(tmp_path / "nowhere.csv")
    (tmp_path / "gone").symlink_to(tmp_path / "no_folder")
    refused = {fifo: "named pipe", tmp_path: "is a folder", "/dev/null": "is a device",
               tmp_path / "link.csv": f"symbolic link to {target}; a link is never replaced",
               tmp_path / "dangling.csv": "nowhere.csv, which does not exist; remove the link",
               tmp_path / "gone" / "x.csv": "gone is a symbolic link to .*no_folder, which does not exist"}
    with writing_as("skysim fly", force=True):
        for path, why in refused.items():
            with pytest.raises(ConfigError, match=why):
                check_writable(path)
            if path == "/dev/null":
                continue  # never written to, even to see it refused: a slip would replace the device
            with pytest.raises(ConfigError, match=why):
                with atomic_path(path) as tmp:
                    tmp.write_text("x")
    assert target.read_text() == "kept\n" and (tmp_path / "link.csv").is_symlink()
    assert not (tmp_path / "no_folder").exists() and not (tmp_path / LEDGER).exists()


def test_files_in_the_commands_own_output_folder_follow_the_folder_rule(tmp_path):
    out = tmp_path / "run"
    for _ in range(2):
        with writing_as("skysim run"), OutputFolder(out, "skysim run"):
            write_json(out / "summary.json", {"ok": True})
            (out / "plots").mkdir(exist_ok=True)
            write_json(out / "plots" / "figure.json", {})
    assert not (out / LEDGER).exists() and not (out / "plots" / LEDGER).exists()
    with writing_as("skysim run"):
        assert check_writable(out / "run.rrd") and check_writable(out / "summary.json")
    with writing_as("skysim replay-log"), pytest.raises(ConfigError, match="did not write it"):
        check_writable(out / "summary.json")
    assert json.loads((out / MARKER).read_text())["command"] == "skysim run"


def test_a_damaged_ledger_counts_as_none(tmp_path):
    out = tmp_path / "a.json"
    with writing_as("epds city"):
        write_json(out, {})
    (tmp_path / LEDGER).write_text("{not json")
    with writing_as("epds city"), pytest.raises(ConfigError, match="did not write it"):
        check_writable(out)
    with writing_as("epds city", force=True):
        write_json(out, {"b": 1})
    assert set(ledger(tmp_path)) == {"a.json"}


def test_a_full_disk_names_the_file_and_keeps_what_was_there(tmp_path):
    out = tmp_path / "c.csv"
    with writing_as("epds city"):
        write_json(out, {"old": 1})
        with pytest.raises(ConfigError, match=f"cannot write {out}: no space is left on its disk"):
            with atomic_path(out) as tmp:
                tmp.write_text("partial")
                raise OSError(errno.ENOSPC, "Error writing bytes to file. Detail: [errno 28] No space left on device")
    assert json.loads(out.read_text()) == {"old": 1}
    assert sorted(p.name for p in tmp_path.iterdir()) == [LEDGER, "c.csv"]


def test_a_recording_follows_the_same_rule(tmp_path):
    import rerun as rr
    import rerun.blueprint as rrb

    from skysim.output.recording import _save

    def send(stream):
        stream.log("point", rr.Points3D([[0.0, 0.0, 0.0]]))

    path = tmp_path / "flight.rrd"
    with writing_as("skysim fly"):
        _save(path, "app", "id", rrb.Blueprint(), send)
        _save(path, "app", "id", rrb.Blueprint(), send)
    assert path.stat().st_size > 0 and "flight.rrd" in ledger(tmp_path)
    user = tmp_path / "user.rrd"
    user.write_bytes(b"mine")
    with writing_as("skysim fly"), pytest.raises(ConfigError, match="user.rrd exists"):
        _save(user, "app", "id", rrb.Blueprint(), send)
    assert user.read_bytes() == b"mine"
    assert not [p for p in tmp_path.iterdir() if p.suffix == ".tmp"]


def test_the_command_line_reruns_over_its_own_file_and_refuses_a_users(tmp_path, capsys):
    from epds.cli import main

    out = tmp_path / "city.csv"
    assert main(["city", "--network", "city:12", "--out", str(out)]) == 0
    assert main(["city", "--network", "city:12", "--out", str(out)]) == 0
    assert main(["city", "--network", f"file:{out}", "--out", str(out), "--force"]) == 2
    user = tmp_path / "user.csv"
    user.write_text("mine\n")
    capsys.readouterr()
    assert main(["city", "--network", "city:12", "--out", str(user)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(user) in err[0] and "--force" in err[0] and user.read_text() == "mine\n"
    assert main(["city", "--network", "city:12", "--out", str(user), "--force"]) == 0
    assert user.read_text().startswith("id,") and ledger(tmp_path)["user.csv"]["command"] == "epds city"


def test_a_library_caller_keeps_no_ledger_but_is_refused_devices_and_links(tmp_path):
    mine = tmp_path / "notebook.json"
    mine.write_text("{}")
    write_json(mine, {"replaced": True})
    assert json.loads(mine.read_text()) == {"replaced": True} and not (tmp_path / LEDGER).exists()
    (tmp_path / "link.json").symlink_to(mine)
    with pytest.raises(ConfigError, match="symbolic link"):
        write_json(tmp_path / "link.json", {})
    with pytest.raises(ConfigError, match="is a device"):
        check_writable("/dev/null")
