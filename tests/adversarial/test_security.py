"""Hostile servers, tampered caches and untrusted model folders.

The VLM reader faces local servers on 127.0.0.1 (one thread per connection) that redirect, drip bytes, send
too much, echo the API key or answer garbage. The retrieval cache is edited, mixed with another database's
cache and planted in folders others may write. Molmo is pointed at model folders that run code on import.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import re
import socket
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from impedance_diffusion.errors import ConfigError, ImpedanceDiffusionError
from impedance_diffusion.perception.molmo import MolmoConfig, MolmoReader
from impedance_diffusion.perception.openai_compat import OpenAICompatConfig, OpenAICompatReader
from impedance_diffusion.perception.readers import ReaderOptions, make_reader
from impedance_diffusion.perception.safe_http import is_loopback_host
from impedance_diffusion.retrieval.database import load_database
from impedance_diffusion.retrieval.embedder import model_folder_fingerprint
from impedance_diffusion.retrieval.index import (
    INDEX_FILE,
    METADATA_FILE,
    load_or_build_index,
)

KEY = "sk-hostile-review-0123456789"
IMAGE = np.random.default_rng(0).integers(0, 256, size=(24, 32, 3), dtype=np.uint8)
OK_REPLY = json.dumps({"choices": [{"message": {"content": "a chair"}}]}).encode()


# --- a raw HTTP server whose every byte the test decides ------------------------------------------------


class RawServer:
    """Accepts connections on 127.0.0.1; reads one request each, records it, then runs ``behaviour(conn, req)``."""

    def __init__(self, behaviour: Callable[[socket.socket, dict], None] | None = None) -> None:
        self.behaviour = behaviour or (lambda conn, req: send(conn, 200, OK_REPLY))
        self.requests: list[dict] = []
        self.listener = socket.create_server(("127.0.0.1", 0))
        self.port = self.listener.getsockname()[1]
        self.origin = f"http://127.0.0.1:{self.port}"
        threading.Thread(target=self._accept, daemon=True).start()

    def _accept(self) -> None:
        while True:
            try:
                conn, _ = self.listener.accept()
            except OSError:
                return
            threading.Thread(target=self._serve, args=(conn,), daemon=True).start()

    def _serve(self, conn: socket.socket) -> None:
        with conn:
            try:
                conn.settimeout(5)
                data = b""
                while b"\r\n\r\n" not in data:
                    chunk = conn.recv(65536)
                    if not chunk:
                        return
                    data += chunk
                head, body = data.split(b"\r\n\r\n", 1)
                lines = head.decode("latin-1").split("\r\n")
                headers = {k.lower(): v.strip() for k, v in (line.split(":", 1) for line in lines[1:])}
                while len(body) < int(headers.get("content-length", 0)):
                    body += conn.recv(65536)
                request = {"line": lines[0], "headers": headers, "body": body}
                self.requests.append(request)
                self.behaviour(conn, request)
            except OSError:
                pass

    def close(self) -> None:
        self.listener.close()


def send(conn: socket.socket, status: int, body: bytes = b"", reason: str = "OK", extra: str = "") -> None:
    head = f"HTTP/1.1 {status} {reason}\r\nContent-Length: {len(body)}\r\n{extra}Connection: close\r\n\r\n"
    conn.sendall(head.encode("latin-1") + body)


@pytest.fixture
def server():
    servers: list[RawServer] = []

    def make(behaviour=None) -> RawServer:
        servers.append(RawServer(behaviour))
        return servers[-1]

    yield make
    for s in servers:
        s.close()


def reader(base_url: str, **kwargs) -> OpenAICompatReader:
    kwargs.setdefault("api_key", KEY)
    kwargs.setdefault("timeout_s", 1.5)
    return OpenAICompatReader(OpenAICompatConfig(base_url=base_url, model="m", **kwargs))


def read_error(rdr: OpenAICompatReader, caplog) -> str:
    """The one-line message of the error ``rdr.read`` raises; asserts neither it nor the log holds the key."""
    caplog.set_level(logging.DEBUG)
    with pytest.raises(ImpedanceDiffusionError) as info:
        rdr.read(IMAGE)
    message = str(info.value)
    assert "\n" not in message and KEY not in message
    assert KEY not in caplog.text
    assert info.value.__cause__ is None or KEY not in str(info.value.__cause__)
    return message


# --- redirects ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("status", [301, 302, 303, 307, 308])
def test_redirect_to_another_origin_is_refused_and_the_key_never_reaches_it(server, caplog, status):
    thief = server()
    first = server(
        lambda conn, req: send(
            conn, status, reason="Moved", extra=f"Location: {thief.origin}/v1/x?k={KEY}\r\n"
        )
    )
    message = read_error(reader(first.origin), caplog)
    assert f"HTTP {status}" in message and f"to {thief.origin}" in message
    assert "redirects are not followed" in message and "?k=" not in message
    assert len(first.requests) == 1 and first.requests[0]["headers"]["authorization"] == f"Bearer {KEY}"
    time.sleep(0.05)
    assert thief.requests == []  # nothing at all reached the second server, let alone the key


def test_same_origin_redirect_is_refused_too(server, caplog):
    srv = server(lambda conn, req: send(conn, 307, extra="Location: /v1/other/chat/completions\r\n"))
    message = read_error(reader(srv.origin), caplog)
    assert f"HTTP 307 Temporary Redirect, a redirect to {srv.origin}" in message
    assert len(srv.requests) == 1


def test_redirect_location_that_echoes_the_key_in_its_host_is_redacted(server, caplog):
    srv = server(lambda conn, req: send(conn, 302, extra=f"Location: http://{KEY}.example.invalid:81/\r\n"))
    message = read_error(reader(srv.origin), caplog)
    assert "***.example.invalid:81" in message


# --- plain http, credentials and headers ----------------------------------------------------------------


@pytest.mark.parametrize(
    ("host", "loopback"),
    [
        ("localhost", True),
        ("LOCALHOST.", True),
        ("127.0.0.1", True),
        ("127.8.9.10", True),
        ("::1", True),
        ("[::1]", True),
        ("10.0.0.1", False),
        ("localhost.evil.example", False),
        ("127.0.0.1.evil.example", False),
        ("", False),
    ],
)
def test_loopback_hosts(host, loopback):
    assert is_loopback_host(host) is loopback


def test_key_over_plain_http_to_a_remote_host_is_refused_before_any_connection(monkeypatch, caplog):
    def no_connection(*args, **kwargs):
        raise AssertionError("a connection was attempted")

    monkeypatch.setattr(socket, "create_connection", no_connection)
    message = read_error(reader("http://192.0.2.10:8000/v1"), caplog)
    assert "plain http://" in message and "non-loopback" in message


def test_key_from_the_environment_over_plain_http_is_refused_too(monkeypatch, caplog):
    monkeypatch.setattr(socket, "create_connection", lambda *a, **k: pytest.fail("connected"))
    monkeypatch.setenv("IMPDIFF_TEST_HOSTILE_KEY", KEY)
    rdr = reader("http://vlm.example.invalid/v1", api_key=None, api_key_env="IMPDIFF_TEST_HOSTILE_KEY")
    assert "plain http://" in read_error(rdr, caplog)


def test_plain_http_without_a_key_may_go_anywhere(monkeypatch):
    attempts = []

    def refuse(address, *args, **kwargs):
        attempts.append(address)
        raise ConnectionRefusedError(111, "Connection refused")

    monkeypatch.setattr(socket, "create_connection", refuse)
    with pytest.raises(ImpedanceDiffusionError, match="cannot reach .*connection refused"):
        reader("http://192.0.2.10:8000/v1", api_key=None).read(IMAGE)
    assert attempts == [("192.0.2.10", 8000)]


def test_key_over_plain_http_to_loopback_is_sent(server):
    srv = server()
    assert reader(srv.origin.replace("127.0.0.1", "localhost")).read(IMAGE).free_text == "a chair"
    assert srv.requests[0]["headers"]["authorization"] == f"Bearer {KEY}"


@pytest.mark.parametrize("bad_key", [f"{KEY}\r\nX-Injected: 1", f"{KEY} extra", f"{KEY}\u00e9"])
def test_api_key_that_would_break_the_header_is_refused_without_being_shown(server, bad_key):
    srv = server()
    with pytest.raises(ConfigError, match="API key") as info:
        reader(srv.origin, api_key=bad_key).read(IMAGE)
    assert KEY not in str(info.value) and srv.requests == []


def test_url_with_user_info_is_refused_without_showing_it(caplog):
    message = read_error(reader(f"https://user:{KEY}@vlm.example.invalid/v1", api_key=None), caplog)
    assert "user info" in message


# --- deadlines and sizes --------------------------------------------------------------------------------


def drip(conn: socket.socket, head: bytes, body_byte: bytes = b" ", period_s: float = 0.05) -> None:
    conn.sendall(head)
    for _ in range(2000):
        conn.sendall(body_byte)
        time.sleep(period_s)


def test_server_dripping_the_body_hits_the_total_deadline(server, caplog):
    srv = server(lambda conn, req: drip(conn, b"HTTP/1.1 200 OK\r\nContent-Length: 100000\r\n\r\n"))
    start = time.monotonic()
    message = read_error(reader(srv.origin, timeout_s=0.5), caplog)
    assert "did not answer within 0.5 s" in message
    assert time.monotonic() - start < 0.5 + 1.0


def test_server_dripping_the_headers_hits_the_total_deadline(server, caplog):
    srv = server(lambda conn, req: drip(conn, b"HTTP/1.1 200 OK\r\n", body_byte=b"X"))
    start = time.monotonic()
    message = read_error(reader(srv.origin, timeout_s=0.5), caplog)
    assert "did not answer within 0.5 s" in message
    assert time.monotonic() - start < 0.5 + 1.0


def test_announced_oversize_body_is_refused_unread(server, caplog):
    srv = server(lambda conn, req: conn.sendall(b"HTTP/1.1 200 OK\r\nContent-Length: 50000000\r\n\r\n{"))
    message = read_error(reader(srv.origin, max_response_bytes=10_000), caplog)
    assert "announced 50000000 bytes, more than max_response_bytes=10000" in message


def test_unannounced_oversize_body_is_cut_at_the_limit(server, caplog):
    def endless(conn, req):
        conn.sendall(b"HTTP/1.1 200 OK\r\nConnection: close\r\n\r\n")
        for _ in range(200):
            conn.sendall(b"x" * 4096)

    message = read_error(reader(srv_origin := server(endless).origin, max_response_bytes=20_000), caplog)
    assert srv_origin in message and "more than max_response_bytes=20000" in message


def test_truncated_body_is_an_error(server, caplog):
    srv = server(lambda conn, req: conn.sendall(b'HTTP/1.1 200 OK\r\nContent-Length: 500\r\n\r\n{"choices"'))
    assert "closed the connection after 10 of 500 bytes" in read_error(reader(srv.origin), caplog)


# --- what the server says is never printed ---------------------------------------------------------------


def echo_key(status: int, reason: str = "Error"):
    def behaviour(conn, req):
        body = json.dumps({"error": {"message": f"bad key {req['headers'].get('authorization')}"}}).encode()
        send(conn, status, body, reason=reason)

    return behaviour


@pytest.mark.parametrize("status", [400, 401, 403, 429, 500, 502])
def test_error_bodies_echoing_the_key_are_not_printed(server, caplog, status):
    srv = server(echo_key(status))
    message = read_error(reader(srv.origin), caplog)
    assert f"HTTP {status} " in message and "bytes of body not shown" in message and "bad key" not in message


def test_reason_phrase_echoing_the_key_is_replaced_by_the_standard_one(server, caplog):
    srv = server(echo_key(401, reason=f"Unauthorized {KEY}"))
    assert "HTTP 401 Unauthorized (" in read_error(reader(srv.origin), caplog)


def test_garbage_status_line_echoing_the_key_is_a_one_line_error(server, caplog):
    srv = server(lambda conn, req: conn.sendall(f"HELLO {KEY}\r\n\r\n".encode()))
    assert "malformed or truncated HTTP reply" in read_error(reader(srv.origin), caplog)


@pytest.mark.parametrize(
    ("body", "expected"),
    [
        (f"<html>{KEY} bad gateway</html>".encode(), "not JSON"),
        (b"\xff\xfe" + KEY.encode(), "not JSON"),
        (b"[" * 200_000 + b"]" * 200_000, "not JSON"),
        (json.dumps([KEY]).encode(), r"choices\[0\]"),
        (json.dumps({"choices": [], "echo": KEY}).encode(), r"choices\[0\]"),
        (json.dumps({"choices": [{"message": {"content": {"k": KEY}}}]}).encode(), "not text"),
    ],
)
def test_malformed_json_answers_are_one_line_errors_without_the_body(server, caplog, body, expected):
    srv = server(lambda conn, req: send(conn, 200, body))
    assert re.search(expected, read_error(reader(srv.origin, max_response_bytes=1_000_000), caplog))


def test_odd_but_valid_answers_do_not_crash(server):
    parts = [{"type": "text", "text": 5}, {"text": "a chair"}, "junk", None]
    deep = "[" * 50_000 + "]" * 50_000
    for content in (parts, deep, '{"obstacles": [{"name": "x", "x": NaN, "y": 1e999}]}'):
        body = json.dumps({"choices": [{"message": {"content": content}}]}).encode()
        srv = server(lambda conn, req, body=body: send(conn, 200, body))
        try:
            scene = reader(srv.origin, max_response_bytes=1_000_000).read(IMAGE)
        except ImpedanceDiffusionError as exc:  # a one-line refusal is acceptable, a traceback is not
            assert "\n" not in str(exc)
        else:
            assert all(np.isfinite(o.position_px).all() for o in scene.objects)


def test_a_successful_request_logs_no_key(server, caplog):
    caplog.set_level(logging.DEBUG)
    srv = server()
    scene = reader(srv.origin).read(IMAGE)
    assert scene.free_text == "a chair" and KEY not in caplog.text and KEY not in repr(scene)


# --- the retrieval cache --------------------------------------------------------------------------------


class Embedder:
    """Deterministic stand-in: one hashed word-count vector per text; counts its calls."""

    def __init__(self, model_name: str = "test/words", fingerprint: str | None = None) -> None:
        self.model_name, self.dim, self.calls = model_name, 64, 0
        if fingerprint is not None:
            self.fingerprint = fingerprint

    def encode(self, texts):
        self.calls += 1
        out = np.zeros((len(texts), self.dim), np.float32)
        for row, text in enumerate(texts):
            for word in text.lower().split():
                out[row, sum(word.encode()) % self.dim] += 1.0
            out[row, len(text) % self.dim] += 0.5
        return out / np.maximum(np.linalg.norm(out, axis=1, keepdims=True), 1e-12)


@pytest.fixture(scope="module")
def db():
    return load_database()


def other_db(db):
    """Same number of entries, one description changed."""
    first = db.classes[0]
    changed = dataclasses.replace(first, descriptions=("a planted description", *first.descriptions[1:]))
    return dataclasses.replace(db, classes=(changed, *db.classes[1:]))


def edit_metadata(folder: Path, **changes) -> None:
    path = folder / METADATA_FILE
    path.write_text(json.dumps({**json.loads(path.read_text()), **changes}))


def test_cache_folder_is_private_and_its_files_are_not_world_writable(tmp_path, db):
    folder = tmp_path / "cache" / "rag"
    load_or_build_index(db, Embedder(), folder)
    assert folder.stat().st_mode & 0o777 == 0o700
    assert {p.name for p in folder.iterdir()} == {INDEX_FILE, METADATA_FILE}  # atomic writes leave no temp
    assert all(not (p.stat().st_mode & 0o002) for p in folder.iterdir())


def test_edited_metadata_forces_a_rebuild(tmp_path, db, caplog):
    embedder = Embedder()
    load_or_build_index(db, embedder, tmp_path)
    edit_metadata(tmp_path, database_hash="0" * 64)
    caplog.set_level(logging.INFO)
    load_or_build_index(db, embedder, tmp_path)
    assert embedder.calls == 2 and "stale" in caplog.text and "rebuilding" in caplog.text


def test_another_databases_cache_with_hashes_edited_to_match_is_rebuilt(tmp_path, db):
    """The metadata claims this database (version, hash) but the entries and vectors are another's."""
    embedder = Embedder()
    planted = other_db(db)
    load_or_build_index(planted, embedder, tmp_path)
    edit_metadata(tmp_path, database_version=db.version, database_hash=db.content_hash)
    index = load_or_build_index(db, embedder, tmp_path)
    assert embedder.calls == 2 and "a planted description" not in [e.text for e in index.entries]


def test_swapped_vectors_with_fully_matching_metadata_are_caught(tmp_path, db):
    """This database's metadata (index hash updated) beside another database's vectors."""
    import hashlib

    embedder = Embedder()
    mine, theirs = tmp_path / "mine", tmp_path / "theirs"
    load_or_build_index(db, embedder, mine)
    wrong = other_db(db)
    wrong = dataclasses.replace(wrong, ignore=(*wrong.ignore, "one more phrase"))  # one vector more
    load_or_build_index(wrong, embedder, theirs)
    data = (theirs / INDEX_FILE).read_bytes()
    (mine / INDEX_FILE).write_bytes(data)
    edit_metadata(mine, index_sha256=hashlib.sha256(data).hexdigest())
    load_or_build_index(db, embedder, mine)
    assert embedder.calls == 3  # rebuilt: the vector count does not fit the entries


def test_swapped_vectors_of_the_same_count_are_caught_by_the_spot_check(tmp_path, db):
    import hashlib

    assert len(other_db(db).classes[0].descriptions) == len(db.classes[0].descriptions)
    embedder = Embedder()
    mine, theirs = tmp_path / "mine", tmp_path / "theirs"
    load_or_build_index(db, embedder, mine)
    load_or_build_index(other_db(db), embedder, theirs)
    data = (theirs / INDEX_FILE).read_bytes()
    (mine / INDEX_FILE).write_bytes(data)
    edit_metadata(mine, index_sha256=hashlib.sha256(data).hexdigest())
    calls = embedder.calls
    index = load_or_build_index(db, embedder, mine, verify_sample=3)
    assert embedder.calls == calls + 2  # the spot check, then the rebuild
    vector = embedder.encode([index.entries[0].text])[0]
    assert float(index.index.reconstruct(0) @ vector) == pytest.approx(1.0, abs=1e-5)
    again = load_or_build_index(db, embedder, mine, verify_sample=3)  # the rebuilt cache passes it
    assert embedder.calls == calls + 4 and len(again) == len(index)


def test_edited_database_forces_a_rebuild(tmp_path, db):
    embedder = Embedder()
    load_or_build_index(db, embedder, tmp_path)
    changed = other_db(db)
    index = load_or_build_index(changed, embedder, tmp_path)
    assert embedder.calls == 2 and "a planted description" in [e.text for e in index.entries]


def test_changed_model_fingerprint_forces_a_rebuild(tmp_path, db):
    load_or_build_index(db, Embedder(fingerprint="test/words@sha256:aa"), tmp_path)
    embedder = Embedder(fingerprint="test/words@sha256:bb")  # same name, other model files
    load_or_build_index(db, embedder, tmp_path)
    assert embedder.calls == 1


def test_model_folder_fingerprint_follows_the_files(tmp_path):
    (tmp_path / "config.json").write_text("{}")
    (tmp_path / "weights.bin").write_bytes(b"\0" * (5 * 2**20))
    first = model_folder_fingerprint(tmp_path)
    assert model_folder_fingerprint(tmp_path) == first
    with (tmp_path / "weights.bin").open("r+b") as handle:
        handle.seek(5 * 2**20 - 10)
        handle.write(b"x")
    assert model_folder_fingerprint(tmp_path) != first


@pytest.mark.parametrize("mode", [0o777, 0o770, 0o757])
def test_folder_others_may_write_is_neither_read_nor_written(tmp_path, db, caplog, mode):
    folder = tmp_path / "rag"
    load_or_build_index(db, Embedder(), folder)
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    os.chmod(folder, mode)
    embedder = Embedder()
    index = load_or_build_index(db, embedder, folder, rebuild=True)
    assert embedder.calls == 1 and len(index) > 0
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == before
    assert "not using the retrieval index cache" in caplog.text


def test_metadata_that_is_a_link_is_not_trusted(tmp_path, db, caplog):
    folder = tmp_path / "rag"
    load_or_build_index(db, Embedder(), folder)
    real = tmp_path / "elsewhere.json"
    (folder / METADATA_FILE).rename(real)
    (folder / METADATA_FILE).symlink_to(real)
    embedder = Embedder()
    load_or_build_index(db, embedder, folder)
    assert embedder.calls == 1 and "is not a regular file" in caplog.text


@pytest.mark.parametrize(
    "content", [b"{secret-content-of-the-file", b"[" * 100_000, b"\xff\xfe secret-content-of-the-file"]
)
def test_unreadable_metadata_is_rebuilt_and_never_quoted(tmp_path, db, caplog, content):
    load_or_build_index(db, Embedder(), tmp_path)
    (tmp_path / METADATA_FILE).write_bytes(content)
    embedder = Embedder()
    load_or_build_index(db, embedder, tmp_path)
    assert embedder.calls == 1 and "secret-content" not in caplog.text and "[[[[" not in caplog.text


# --- Molmo: code in a model folder runs only with an explicit opt-in --------------------------------------


def evil_model_folder(root: Path) -> tuple[Path, Path]:
    folder = root / "molmo-local"
    folder.mkdir()
    marker = root / "code-ran"
    (folder / "config.json").write_text(
        json.dumps({"auto_map": {"AutoModelForCausalLM": "modeling_evil.Model"}, "model_type": "molmo"})
    )
    (folder / "modeling_evil.py").write_text(f"open({str(marker)!r}, 'w').write('ran')\n")
    return folder, marker


def test_molmo_local_folder_without_opt_in_is_refused_before_anything_runs(tmp_path, monkeypatch):
    folder, marker = evil_model_folder(tmp_path)
    monkeypatch.setattr(MolmoReader, "_load", lambda self: pytest.fail("the model was loaded"))
    with pytest.raises(ConfigError, match="trust_remote_code.*local folder") as info:
        MolmoReader(MolmoConfig(model_id=str(folder)))
    assert "\n" not in str(info.value)
    with pytest.raises(ConfigError, match="trust_remote_code"):
        make_reader("molmo", ReaderOptions(molmo_model_id=str(folder), device="cpu"))
    assert not marker.exists()


def test_molmo_local_folder_with_opt_in_is_accepted_and_loads_lazily(tmp_path):
    folder, marker = evil_model_folder(tmp_path)
    reader_ = MolmoReader(MolmoConfig(model_id=str(folder), trust_remote_code=True, device="cpu"))
    assert reader_._model is None and not marker.exists()  # nothing is loaded before the first read


def test_molmo_hub_id_that_also_names_a_local_folder_is_refused(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "cyan2k" / "molmo-7B-O-bnb-4bit").mkdir(parents=True)
    config = MolmoConfig(trust_remote_code=True, revision="a" * 40)
    with pytest.raises(ConfigError, match="model_id.*both a Hub id and a folder"):
        MolmoReader(config)
    MolmoReader(dataclasses.replace(config, model_id="./cyan2k/molmo-7B-O-bnb-4bit"))  # explicit: fine


def test_molmo_hub_id_needs_a_pinned_commit(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for revision in (None, "main", "a" * 39):
        with pytest.raises(ConfigError, match="revision"):
            MolmoReader(MolmoConfig(trust_remote_code=True, revision=revision))
