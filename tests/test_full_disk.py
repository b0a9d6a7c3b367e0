"""Figures and reports on a full disk (a 1 MiB tmpfs that fills): one line naming the file that
could not be written, no temporary file left beside it, and a command whose every figure failed
exits non-zero. matplotlib's PDF writer turns the OSError of a full disk into an AttributeError
from its clean-up; the write error is what must be reported."""
import errno

import pytest

from harness import files, plots, stops, sweep
from harness.cli import main
from harness.sweep.lock import FolderLock

from small_disk import fill, small_disk  # noqa: F401 (a fixture)
from sweep_folders import TINY
from test_plots import table


def _temporaries(folder):
    return sorted(p.name for p in folder.rglob("*") if p.name.endswith(".tmp"))


def _one_line(capsys, argv, rc=2):
    got = main([str(a) for a in argv])
    err = capsys.readouterr().err.strip()
    assert got == rc, (got, err)
    assert err and len(err.splitlines()) == 1 and "Traceback" not in err, err
    return err


@pytest.fixture
def half_a_pdf(tmp_path, small_disk):
    """A results.csv on the small disk, and the disk filled so that the first figure's PNG fits
    but its PDF does not (the sizes measured on a disk with room)."""
    first = tmp_path / "time-vs-decals.png"  # the first figure make_plots writes
    plots.plot_vs(plots.prepare(table()), "decals", path=first)
    folder = small_disk / "sweep"
    folder.mkdir()
    table().to_csv(folder / "results.csv", index=False)
    fill(small_disk, first.stat().st_size + first.with_suffix(".pdf").stat().st_size // 2 + 4096)
    return folder, first.name


def test_plot_on_a_full_disk_names_the_pdf_and_leaves_no_temporary(capsys, half_a_pdf):
    folder, first = half_a_pdf
    err = _one_line(capsys, ["plot", folder])
    pdf = folder / first.replace(".png", ".pdf")
    assert f"{pdf}: cannot be written (No space left on device); free some space" in err, err
    assert "AttributeError" not in err and "Stream" not in err
    assert _temporaries(folder) == [] and not pdf.exists()


def test_plots_after_a_sweep_on_a_full_disk_say_which_file_and_free_the_folder(half_a_pdf):
    folder, first = half_a_pdf
    logs = []
    assert plots.plots_after(folder, logs.append) == []
    assert len(logs) == 1 and logs[0].startswith(f"plots failed: {folder / first.replace('.png', '.pdf')}: "
                                                 "cannot be written (No space left on device)"), logs
    assert _temporaries(folder) == []  # a .NAME.pdf.tmp left here kept the next sweep from taking its lock
    (folder.parent / "filler").unlink()  # once there is room again
    with FolderLock(folder):
        assert (folder / "sweep.lock").exists()


def test_figure_write_reports_the_os_error_behind_matplotlibs_attribute_error(tmp_path, monkeypatch):
    """Without a small disk: the PDF writer's clean-up error with an ENOSPC as its context."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig = plt.figure()

    def savefig(*a, **kw):
        try:
            raise OSError(errno.ENOSPC, "No space left on device")
        except OSError:
            raise AttributeError("'Stream' object has no attribute 'pos'")

    monkeypatch.setattr(fig, "savefig", savefig)
    with pytest.raises(files.WriteError, match=r"f\.pdf: No space left on device \(free some space\)"):
        files.save_figure(fig, tmp_path / "f.pdf")
    monkeypatch.setattr(fig, "savefig", lambda *a, **kw: 1 / 0)  # any other error is not a write error
    with pytest.raises(ZeroDivisionError):
        files.save_figure(fig, tmp_path / "f.pdf")
    plt.close(fig)
    assert list(tmp_path.iterdir()) == []


def test_paper_report_whose_every_figure_failed_exits_non_zero(ctx, capsys, small_disk):
    out = small_disk / "paper"
    sweep.run_sweep(sweep.parse_spec(TINY), out / "decals", ctx=ctx, progress=False, make_plots=False,
                    log=lambda *a: None)
    fill(small_disk, 40_000)  # room for table.md and claims.json, not for a figure
    err = _one_line(capsys, ["paper", "--report-only", "--quick", "--only", "decals", "--out", out])
    assert err.startswith("decalbench paper: error: no figure could be written (decals: ") and \
        "No space left on device" in err and f"{out / 'table.md'} and claims.json are written" in err, err
    assert (out / "table.md").read_text().startswith("#") and _temporaries(out) == []


def test_paper_report_on_a_disk_with_no_room_names_its_file(ctx, capsys, small_disk):
    out = small_disk / "paper"
    sweep.run_sweep(sweep.parse_spec(TINY), out / "decals", ctx=ctx, progress=False, make_plots=False,
                    log=lambda *a: None)
    fill(small_disk, 0)
    err = _one_line(capsys, ["paper", "--report-only", "--quick", "--only", "decals", "--out", out])
    assert f"cannot write {out / 'table.md'}: No space left on device" in err, err
    assert _temporaries(out) == [] and not (out / "table.md").exists()


def test_ikkala_table_on_a_full_disk_is_whole_or_absent(capsys, small_disk):
    out = small_disk / "ik"
    out.mkdir()
    (out / "table.md").write_text("the last whole table\n")
    fill(small_disk, 0)
    err = _one_line(capsys, ["ikkala", "--report-only", "--out", out])
    assert f"cannot write {out / 'table.md'}: No space left on device" in err, err
    assert (out / "table.md").read_text() == "the last whole table\n" and _temporaries(out) == []


def test_ikkala_stopped_says_how_to_continue(capsys, monkeypatch, tmp_path):
    from harness import ikkala

    def stopped(*a, **kw):
        raise stops.Terminated()

    monkeypatch.setattr(ikkala, "run", stopped)
    err = _one_line(capsys, ["ikkala", "--out", tmp_path / "ik"], rc=143)
    assert err == "decalbench ikkala: terminated; rerun the same command to continue"


def test_hardcases_table_on_a_full_disk_is_one_line(capsys, monkeypatch, small_disk):
    from harness.hardcases import runner
    monkeypatch.setattr(runner, "run_case", lambda ctx, case: [])  # the cases' minutes are not what is tested
    fill(small_disk, 0)
    out = small_disk / "hard.md"
    assert runner.main(["--out", str(out), "--case", "grazing", "--no-validation"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith(f"hardcases: error: cannot write {out}: No space left on device"), err
    assert "Traceback" not in "\n".join(err) and _temporaries(small_disk) == [] and not out.exists()
