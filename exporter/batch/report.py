"""A batch's reports: `batch.jsonl` (a row per item, written as items finish), a JUnit XML
for CI, the summary table, and the progress line (or JSON events) while it runs."""

from __future__ import annotations

import json
import sys
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

ROWS = "batch.jsonl"
JUNIT = "batch.junit.xml"


def read_rows(path: Path) -> list[dict]:
    """The rows of an earlier `batch.jsonl` (a torn last line, from a crash, is ignored)."""
    rows = []
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except OSError:
        return rows
    for line in lines:
        try:
            rows.append(json.loads(line))
        except ValueError:
            continue
    return rows


class RowLog:
    """`batch.jsonl`, one JSON row appended and flushed per finished item."""

    def __init__(self, path: Path):
        self.file = path.open("w", encoding="utf-8")

    def add(self, row: dict) -> None:
        self.file.write(json.dumps(row, default=str) + "\n")
        self.file.flush()

    def close(self) -> None:
        self.file.close()


def write_junit(path: Path, kind: str, rows: list[dict], seconds: float) -> None:
    """One test case per item (`wakeup.batch.build` / `.validate`); failed items carry their
    exit code, stage and message, up-to-date items are passes."""
    failures = sum(r["status"] != "ok" for r in rows)
    suite = ET.Element(
        "testsuite",
        name=f"wakeup batch {kind}",
        tests=str(len(rows)),
        failures=str(failures),
        errors="0",
        skipped="0",
        time=f"{seconds:.3f}",
    )
    for r in rows:
        case = ET.SubElement(
            suite,
            "testcase",
            classname=f"wakeup.batch.{kind}",
            name=r["name"],
            time=f"{r.get('seconds') or 0:.3f}",
        )
        if r["status"] != "ok":
            where = f" in {r['stage']}" if r.get("stage") else ""
            fail = ET.SubElement(
                case,
                "failure",
                message=r.get("message", ""),
                type=f"exit {r.get('exit_code')}{where}",
            )
            fail.text = f"{r['source']}: {r['status']}{where} (exit {r.get('exit_code')})\n"
        elif r.get("skipped"):
            ET.SubElement(case, "system-out").text = "up to date: not redone"
    root = ET.Element("testsuites")
    root.append(suite)
    ET.indent(root)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_bytes(ET.tostring(root, encoding="utf-8", xml_declaration=True))
    tmp.replace(path)


def summary_table(kind: str, rows: list[dict], seconds: float) -> list[str]:
    """Fixed-width lines: one per item, then the totals."""
    head = ["item", "status", "exit", "stage", "seconds"]
    head += ["IoU", "PSNR", "stretch_cm"] if kind == "build" else ["errors", "warnings"]
    table = [[*head, "message"]]
    for r in rows:
        status = "skipped" if r.get("skipped") else r["status"]
        cells = [r["name"], status, str(r.get("exit_code", "")), r.get("stage") or "-"]
        cells.append(f"{r['seconds']:.1f}" if r.get("seconds") is not None else "-")
        if kind == "build":
            m = r.get("metrics") or {}
            cells += [_num(m.get("silhouette_iou"), 3), _num(m.get("psnr_db"), 1)]
            cells.append(_num(m.get("max_edge_elongation_cm"), 1))
        else:
            cells += [str(r.get("errors", "-")), str(r.get("warnings", "-"))]
        message = r.get("message") or ""
        table.append([*cells, message if len(message) <= 70 else message[:69] + "…"])
    widths = [max(len(row[c]) for row in table) for c in range(len(head))]
    lines = [
        "  ".join([*(c.ljust(w) for c, w in zip(row[:-1], widths, strict=True)), row[-1]])
        for row in table
    ]
    lines.insert(1, "  ".join("-" * w for w in widths))
    lines += ["", totals_line(kind, rows, seconds)]
    return lines


def totals_line(kind: str, rows: list[dict], seconds: float) -> str:
    ok = sum(r["status"] == "ok" for r in rows)
    skipped = sum(bool(r.get("skipped")) for r in rows)
    failed = sum(r["status"] == "failed" for r in rows)
    cut = sum(r["status"] == "interrupted" for r in rows)
    done = sum(not r.get("skipped") and r["status"] != "interrupted" for r in rows)
    unit = "photos/min" if kind == "build" else "assets/min"
    rate = f", {60 * done / seconds:.1f} {unit}" if seconds > 0 and done else ""
    extra = f", {cut} interrupted" if cut else ""
    return (
        f"{len(rows)} item(s): {ok} ok ({skipped} up to date), {failed} failed{extra} "
        f"in {seconds:.1f} s{rate}"
    )


def _num(v, digits: int) -> str:
    return "-" if v is None else f"{v:.{digits}f}"


@dataclass
class BatchProgress:
    """Progress of the whole batch on stderr: "text" (a live line on a terminal, else a line
    per finished item), "json" (one event per line), or "quiet"."""

    total: int
    mode: str = "text"
    stream: TextIO = field(default_factory=lambda: sys.stderr)
    t0: float = field(default_factory=time.monotonic)
    done: int = 0
    worked: int = 0  # finished items that were not skipped (they set the rate)
    failed: int = 0

    def start(self, name: str, pid: int | None = None) -> None:
        if self.mode == "json":
            self._json({"event": "start", "name": name, "pid": pid})

    def finish(self, row: dict, worked: bool = True) -> None:
        """An item ended; `worked` is False for one that needed no worker (up to date, or
        failed before any work), which does not count towards the rate."""
        self.done += 1
        self.failed += row["status"] != "ok"
        self.worked += worked
        rate, eta = self.rate_eta()
        if self.mode == "json":
            self._json(
                {
                    "event": "done",
                    "name": row["name"],
                    "status": row["status"],
                    "skipped": bool(row.get("skipped")),
                    "exit_code": row.get("exit_code"),
                    "stage": row.get("stage"),
                    "message": row.get("message"),
                    "done": self.done,
                    "total": self.total,
                    "per_minute": rate,
                    "eta_s": eta,
                }
            )
        elif self.mode == "text":
            status = "skipped" if row.get("skipped") else row["status"]
            line = f"[{self.done}/{self.total}] {row['name']}: {status}"
            if row["status"] != "ok":
                line += f" (exit {row.get('exit_code')}, {row.get('stage')}): {row.get('message')}"
            tail = f"{rate:.1f}/min, ETA {_clock(eta)}" if rate else ""
            if self.stream.isatty():
                bar = self._bar()
                self.stream.write(f"\r\033[K{line}\n\r{bar} {tail}")
            else:
                self.stream.write(f"{line}{'  ' + tail if tail else ''}\n")
            self.stream.flush()

    def close(self) -> None:
        if self.mode == "text" and self.stream.isatty():
            self.stream.write("\n")
            self.stream.flush()

    def rate_eta(self) -> tuple[float | None, float | None]:
        """Items per minute so far (the worked ones), and seconds left at that rate."""
        elapsed = time.monotonic() - self.t0
        if not self.worked or elapsed <= 0:
            return None, None
        per_s = self.worked / elapsed
        return round(60 * per_s, 2), round((self.total - self.done) / per_s, 1)

    def _bar(self, width: int = 30) -> str:
        full = round(width * self.done / max(self.total, 1))
        bar = "#" * full + "-" * (width - full)
        return f"[{bar}] {self.done}/{self.total} ({self.failed} failed)"

    def _json(self, rec: dict) -> None:
        print(json.dumps(rec), file=self.stream, flush=True)


def _clock(seconds: float | None) -> str:
    if seconds is None:
        return "?"
    m, s = divmod(round(seconds), 60)
    h, m = divmod(m, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"
