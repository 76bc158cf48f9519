"""Open a page in headless Chromium over the DevTools protocol (stdlib only) and report what happened.

A tiny WebSocket client is enough for the DevTools protocol: we send masked text frames and read
the browser's frames. `inspect_page` loads a file, waits for the load event, checks that every
image decoded, lists tables cut off by a scroll box (on screen and with the print style sheet),
collects console messages, exceptions and network requests, and saves a full-page screenshot
(optionally with the page's scripts disabled). `click_header` clicks a table header with the mouse
and reads the column before and after.
"""

from __future__ import annotations

import base64
import contextlib
import json
import os
import shutil
import signal
import socket
import struct
import subprocess
import tempfile
import time
import urllib.request
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome", "chrome")
CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-extensions",
    "--disable-dev-shm-usage",
    "--hide-scrollbars",
    "--remote-debugging-port=0",
)

#: Tables cut off by a scrolling or clipping ancestor shorter than the table (section id: first header).
CLIPPED_TABLES = """
[...document.querySelectorAll("table")].filter((table) => {
  for (let box = table.parentElement; box && box !== document.body; box = box.parentElement) {
    if (getComputedStyle(box).overflowY !== "visible" && box.clientHeight + 1 < table.offsetHeight) return true;
  }
  return false;
}).map((table) => `${(table.closest("section") || {}).id}: ${(table.querySelector("th") || {}).textContent}`)
"""

#: Tables, images and cards that stick out of their section's content box (section id: tag, first text).
OVERFLOWING = """
[...document.querySelectorAll("section table, section img, section .cards, section svg")].filter((box) => {
  const section = box.closest("section"), style = getComputedStyle(section);
  const right = section.getBoundingClientRect().right - parseFloat(style.paddingRight) - parseFloat(style.borderRightWidth);
  return box.getBoundingClientRect().right > right + 0.5;
}).map((box) => `${box.closest("section").id}: ${box.tagName.toLowerCase()} ${(box.textContent || box.alt || "").trim().slice(0, 30)}`)
"""

#: Runs in the page after load: decode every image, describe sections and tables.
PAGE_CHECKS = """
(async () => {
  const images = await Promise.all([...document.images].map(async (img) => {
    let error = null;
    try { await img.decode(); } catch (e) { error = String(e); }
    return {alt: img.alt, width: img.naturalWidth, height: img.naturalHeight, error,
            shown: img.getBoundingClientRect().width};
  }));
  const sections = [...document.querySelectorAll("section[id]")].map((s) => ({
    id: s.id, title: (s.querySelector("h2") || {}).textContent || null,
    height: s.getBoundingClientRect().height}));
  return {title: document.title, images, sections, scripts: document.scripts.length,
          width: document.documentElement.scrollWidth, height: document.documentElement.scrollHeight,
          text: document.body.innerText, clipped: CLIPPED, overflowing: OVERFLOWING,
          sort_buttons: document.querySelectorAll("th button").length,
          tables: [...document.querySelectorAll("table")].map((t) => ({
            section: (t.closest("section") || {}).id, sortable: t.classList.contains("sortable"),
            rows: t.tBodies.length ? t.tBodies[0].rows.length : 0}))};
})()
""".replace("CLIPPED", CLIPPED_TABLES).replace("OVERFLOWING", OVERFLOWING)


def find_chromium() -> str | None:
    """Path of a Chromium executable, or None."""
    for name in CHROMIUM_NAMES:
        found = shutil.which(name)
        if found:
            return found
    return None


class WebSocket:
    """The client side of RFC 6455, just enough for the DevTools protocol (text frames, no extensions)."""

    def __init__(self, url: str, timeout: float = 30.0):
        assert url.startswith("ws://"), url
        host_port, _, path = url[len("ws://") :].partition("/")
        host, _, port = host_port.partition(":")
        self.sock = socket.create_connection((host, int(port)), timeout=timeout)
        key = base64.b64encode(os.urandom(16)).decode()
        request = (
            f"GET /{path} HTTP/1.1\r\nHost: {host_port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
            f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n"
        )
        self.sock.sendall(request.encode())
        head = b""
        while b"\r\n\r\n" not in head:
            chunk = self.sock.recv(4096)
            if not chunk:
                raise ConnectionError("the browser closed the connection during the handshake")
            head += chunk
        head, _, self._buffer = head.partition(b"\r\n\r\n")
        status = head.split(b"\r\n", 1)[0]
        if b" 101 " not in status + b" ":
            raise ConnectionError(f"websocket handshake refused: {head.decode(errors='replace')}")

    def send(self, text: str) -> None:
        payload = text.encode()
        header = bytearray([0x81])  # FIN + text frame
        if len(payload) < 126:
            header.append(0x80 | len(payload))
        elif len(payload) < 1 << 16:
            header += bytes([0x80 | 126]) + struct.pack("!H", len(payload))
        else:
            header += bytes([0x80 | 127]) + struct.pack("!Q", len(payload))
        mask = os.urandom(4)
        masked = bytes(b ^ mask[i % 4] for i, b in enumerate(payload))
        self.sock.sendall(bytes(header) + mask + masked)

    def _read(self, n: int) -> bytes:
        while len(self._buffer) < n:
            chunk = self.sock.recv(max(65536, n - len(self._buffer)))
            if not chunk:
                raise ConnectionError("the browser closed the connection")
            self._buffer += chunk
        data, self._buffer = self._buffer[:n], self._buffer[n:]
        return data

    def receive(self) -> str:
        """The next complete text message (continuation frames joined; pings answered)."""
        parts: list[bytes] = []
        while True:
            first, second = self._read(2)
            opcode, length = first & 0x0F, second & 0x7F
            if length == 126:
                (length,) = struct.unpack("!H", self._read(2))
            elif length == 127:
                (length,) = struct.unpack("!Q", self._read(8))
            mask = self._read(4) if second & 0x80 else None
            payload = self._read(length)
            if mask:
                payload = bytes(b ^ mask[i % 4] for i, b in enumerate(payload))
            if opcode == 0x8:
                raise ConnectionError("the browser closed the websocket")
            if opcode == 0x9:  # ping -> pong (a server never masks; a client must)
                self.sock.sendall(bytes([0x8A, 0x80 | len(payload)]) + b"\0\0\0\0" + payload)
                continue
            if opcode in (0x0, 0x1, 0x2):
                parts.append(payload)
                if first & 0x80:
                    return b"".join(parts).decode()

    def close(self) -> None:
        self.sock.close()


class DevTools:
    """Commands and events of one DevTools page session."""

    def __init__(self, url: str):
        self.ws = WebSocket(url)
        self.events: list[dict] = []
        self._next_id = 0

    def call(self, method: str, timeout: float = 60.0, **params) -> dict:
        self._next_id += 1
        self.ws.send(json.dumps({"id": self._next_id, "method": method, "params": params}))
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            message = json.loads(self.ws.receive())
            if message.get("id") == self._next_id:
                if "error" in message:
                    raise RuntimeError(f"{method}: {message['error']}")
                return message.get("result", {})
            if "method" in message:
                self.events.append(message)
        raise TimeoutError(f"no answer to {method} within {timeout} s")

    def wait_for(self, event: str, timeout: float = 60.0) -> dict:
        for message in self.events:
            if message["method"] == event:
                return message
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            message = json.loads(self.ws.receive())
            if "method" in message:
                self.events.append(message)
                if message["method"] == event:
                    return message
        raise TimeoutError(f"no {event} within {timeout} s")


@dataclass
class PageReport:
    """What the browser saw: checks evaluated in the page, and what went wrong."""

    checks: dict
    console_errors: list[str] = field(default_factory=list)
    exceptions: list[str] = field(default_factory=list)
    log_errors: list[str] = field(default_factory=list)
    requests: list[str] = field(default_factory=list)
    screenshot: Path | None = None


def _start(executable: str, profile: Path) -> tuple[subprocess.Popen, str]:
    process = subprocess.Popen(
        [executable, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", "about:blank"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,  # its own process group, so that _stop ends the helper processes too
    )
    port_file = profile / "DevToolsActivePort"
    deadline = time.monotonic() + 60
    while not (port_file.is_file() and port_file.read_text().count("\n") >= 1):
        if process.poll() is not None:
            raise RuntimeError(f"chromium exited with status {process.returncode} before DevTools was ready")
        if time.monotonic() > deadline:
            process.kill()
            raise TimeoutError("chromium did not open its DevTools port within 60 s")
        time.sleep(0.05)
    port = int(port_file.read_text().split()[0])
    for _ in range(200):
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=10) as answer:
            pages = [t for t in json.load(answer) if t.get("type") == "page"]
        if pages:
            return process, pages[0]["webSocketDebuggerUrl"]
        time.sleep(0.05)
    process.kill()
    raise RuntimeError("chromium has no page target")


def _stop(process: subprocess.Popen) -> None:
    """End Chromium and every process of its group."""
    for sig, wait in ((signal.SIGTERM, 10), (signal.SIGKILL, None)):
        try:
            os.killpg(process.pid, sig)
        except ProcessLookupError:
            return
        try:
            process.wait(timeout=wait)
            return
        except subprocess.TimeoutExpired:
            continue


@contextlib.contextmanager
def _session(width: int = 1280, scripts: bool = True) -> Iterator[DevTools]:
    """A DevTools page session of a fresh headless Chromium (page scripts off when `scripts` is False)."""
    executable = find_chromium()
    if executable is None:
        raise FileNotFoundError("chromium is not installed")
    # Chromium's helper processes may still touch the profile as they exit; cleanup errors are harmless.
    with tempfile.TemporaryDirectory(prefix="datacur-chromium-", ignore_cleanup_errors=True) as profile:
        process, ws_url = _start(executable, Path(profile))
        try:
            tools = DevTools(ws_url)
            for domain in ("Page", "Runtime", "Log", "Network"):
                tools.call(f"{domain}.enable")
            tools.call(
                "Emulation.setDeviceMetricsOverride",
                width=width,
                height=900,
                deviceScaleFactor=1,
                mobile=False,
            )
            if not scripts:
                tools.call("Emulation.setScriptExecutionDisabled", value=True)
            yield tools
            tools.ws.close()
        finally:
            _stop(process)


def _evaluate(tools: DevTools, expression: str, awaiting: bool = False):
    result = tools.call("Runtime.evaluate", expression=expression, awaitPromise=awaiting, returnByValue=True)
    if "exceptionDetails" in result:
        raise RuntimeError(f"page checks failed: {result['exceptionDetails']}")
    return result["result"].get("value")


def inspect_page(
    path: Path, screenshot: Path, width: int = 1280, max_height: int = 16000, scripts: bool = True
) -> PageReport:
    """Load `path` in headless Chromium, run PAGE_CHECKS, and save a full-page PNG to `screenshot`.

    `scripts=False` loads the page with JavaScript disabled (Emulation.setScriptExecutionDisabled):
    the checks still run, as DevTools evaluates them, but the page's own script does not.
    """
    url = Path(path).resolve().as_uri()
    with _session(width, scripts) as tools:
        tools.call("Page.navigate", url=url)
        tools.wait_for("Page.loadEventFired")
        checks = _evaluate(tools, PAGE_CHECKS, awaiting=True)
        height = min(int(checks["height"]), max_height)
        tools.call(
            "Emulation.setDeviceMetricsOverride",
            width=width,
            height=height,
            deviceScaleFactor=1,
            mobile=False,
        )
        shot = tools.call("Page.captureScreenshot", format="png", captureBeyondViewport=False)
        screenshot.write_bytes(base64.b64decode(shot["data"]))
        # as printed: the same page with the print style sheet applied
        tools.call("Emulation.setEmulatedMedia", media="print")
        checks["print_clipped"] = _evaluate(tools, CLIPPED_TABLES)
    return _summarise(checks, tools.events, url, screenshot)


#: The texts of one column of a table's body rows, and the header cells' aria-sort.
COLUMN_TEXTS = """
((table, column) => ({
  cells: [...table.tBodies[0].rows].map((row) => row.cells[column].textContent.trim()),
  sort: [...table.tHead.rows[0].cells].map((th) => th.getAttribute("aria-sort")),
  footer: table.tFoot ? [...table.tFoot.rows[0].cells].map((cell) => cell.textContent.trim()) : null,
}))(document.querySelector(SELECTOR), COLUMN)
"""

#: Scrolls a header cell into view and gives the centre of its button (or of the cell) in the viewport.
HEADER_CENTRE = """
((th) => {
  th.scrollIntoView({block: "center"});
  const box = (th.querySelector("button") || th).getBoundingClientRect();
  return {x: box.left + box.width / 2, y: box.top + box.height / 2};
})(document.querySelector(SELECTOR).tHead.rows[0].cells[COLUMN])
"""


def click_header(path: Path, selector: str, column: int, clicks: int = 1) -> list[dict]:
    """Load `path`, click the header of `column` of the table `selector` with the mouse `clicks` times
    (Input.dispatchMouseEvent at the header's centre); the column's texts before and after each click."""
    with _session() as tools:
        tools.call("Page.navigate", url=Path(path).resolve().as_uri())
        tools.wait_for("Page.loadEventFired")
        fill = lambda text: text.replace("SELECTOR", json.dumps(selector)).replace("COLUMN", str(column))  # noqa: E731
        seen = [_evaluate(tools, fill(COLUMN_TEXTS))]
        for _ in range(clicks):
            centre = _evaluate(tools, fill(HEADER_CENTRE))
            for kind in ("mousePressed", "mouseReleased"):
                tools.call(
                    "Input.dispatchMouseEvent",
                    type=kind,
                    x=centre["x"],
                    y=centre["y"],
                    button="left",
                    clickCount=1,
                )
            seen.append(_evaluate(tools, fill(COLUMN_TEXTS)))
        errors = [e for e in tools.events if e["method"] == "Runtime.exceptionThrown"]
        if errors:
            raise RuntimeError(f"the page threw: {errors}")
    return seen


def _summarise(checks: dict, events: list[dict], url: str, screenshot: Path) -> PageReport:
    report = PageReport(checks=checks, screenshot=screenshot)
    for event in events:
        method, params = event["method"], event.get("params", {})
        if method == "Runtime.consoleAPICalled" and params.get("type") in ("error", "warning", "assert"):
            report.console_errors.append(
                " ".join(str(a.get("value", a.get("description"))) for a in params["args"])
            )
        elif method == "Runtime.exceptionThrown":
            details = params.get("exceptionDetails", {})
            description = (details.get("exception") or {}).get("description") or details.get("text", "")
            report.exceptions.append(
                f"{description} at {details.get('url', '?')}:{details.get('lineNumber')}"
            )
        elif method == "Log.entryAdded" and params.get("entry", {}).get("level") == "error":
            report.log_errors.append(params["entry"].get("text", ""))
        elif method == "Network.requestWillBeSent":
            requested = params["request"]["url"]
            if not requested.startswith("data:") and requested != url:
                report.requests.append(requested)
    return report
