"""The OpenAI-compatible scene reader against a fake endpoint served by http.server in a thread."""

import os

os.environ.setdefault("HF_HUB_OFFLINE", "1")

import base64
import io
import json
import socket
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from impedance_diffusion.errors import ConfigError, ImpedanceDiffusionError
from impedance_diffusion.perception.base import SceneReader
from impedance_diffusion.perception.openai_compat import OpenAICompatConfig, OpenAICompatReader, message_text

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures" / "vlm"
W, H = 80, 40


class FakeEndpoint:
    """A chat-completions server; set ``status``, ``body`` and ``delay_s`` per test, read ``requests``."""

    def __init__(self) -> None:
        self.status = 200
        self.body = b"{}"
        self.delay_s = 0.0
        self.requests: list[dict] = []
        endpoint = self

        class Handler(BaseHTTPRequestHandler):
            def do_POST(self):  # noqa: N802 - http.server API
                length = int(self.headers.get("Content-Length", 0))
                endpoint.requests.append(
                    {
                        "path": self.path,
                        "headers": dict(self.headers),
                        "body": json.loads(self.rfile.read(length)),
                    }
                )
                if endpoint.delay_s:
                    time.sleep(endpoint.delay_s)
                try:
                    self.send_response(endpoint.status)
                    self.send_header("Content-Type", "application/json")
                    self.send_header("Content-Length", str(len(endpoint.body)))
                    self.end_headers()
                    self.wfile.write(endpoint.body)
                except (BrokenPipeError, ConnectionResetError):
                    pass

            def log_message(self, *args):
                pass

        self.server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.server.daemon_threads = True
        self.thread = threading.Thread(target=self.server.serve_forever, daemon=True)
        self.thread.start()
        self.url = f"http://127.0.0.1:{self.server.server_address[1]}"

    def reply_with(self, fixture_name: str) -> None:
        self.body = (FIXTURES / fixture_name).read_bytes()

    def close(self) -> None:
        self.server.shutdown()
        self.server.server_close()


@pytest.fixture
def endpoint():
    server = FakeEndpoint()
    yield server
    server.close()


def image(width: int = W, height: int = H) -> np.ndarray:
    rng = np.random.default_rng(0)
    return rng.integers(0, 256, size=(height, width, 3), dtype=np.uint8)


def reader_for(endpoint: FakeEndpoint, **kwargs) -> OpenAICompatReader:
    kwargs.setdefault("base_url", endpoint.url + "/v1")
    return OpenAICompatReader(OpenAICompatConfig(model="local-vlm", **kwargs))


def test_request_carries_model_prompt_and_the_image_as_a_data_url(endpoint):
    endpoint.reply_with("openai_text_reply.json")
    reader = reader_for(endpoint)
    assert isinstance(reader, SceneReader)
    img = image()
    reader.read(img)
    (request,) = endpoint.requests
    assert request["path"] == "/v1/chat/completions"
    assert "Authorization" not in request["headers"]
    body = request["body"]
    assert body["model"] == "local-vlm" and body["temperature"] == 0.0 and body["max_tokens"] == 512
    text_part, image_part = body["messages"][0]["content"]
    assert text_part["text"].startswith("Analyze the drone arena image")
    url = image_part["image_url"]["url"]
    assert url.startswith("data:image/png;base64,")
    sent = np.asarray(Image.open(io.BytesIO(base64.b64decode(url.split(",", 1)[1]))))
    np.testing.assert_array_equal(sent, img)  # PNG is lossless and the image is below max_image_side_px


def test_base_url_without_v1_and_api_key_from_environment(endpoint, monkeypatch):
    endpoint.reply_with("openai_text_reply.json")
    monkeypatch.setenv("IMPDIFF_TEST_VLM_KEY", "sk-test-123")
    reader_for(endpoint, base_url=endpoint.url + "/", api_key_env="IMPDIFF_TEST_VLM_KEY").read(image())
    request = endpoint.requests[-1]
    assert request["path"] == "/v1/chat/completions"
    assert request["headers"]["Authorization"] == "Bearer sk-test-123"


def test_json_reply_gives_placed_objects_and_free_text(endpoint):
    endpoint.reply_with("openai_json_reply.json")
    scene = reader_for(endpoint).read(image())
    assert scene.reader == "openai" and scene.image_size == (W, H)
    assert scene.class_texts == ("red cylinder", "blue cylinder", "person")
    np.testing.assert_allclose(
        [o.position_px for o in scene.objects],
        [(0.25 * W - 0.5, 0.5 * H - 0.5), (0.75 * W - 0.5, 0.5 * H - 0.5), (0.5 * W - 0.5, 0.1 * H - 0.5)],
    )
    assert scene.objects[2].confidence == pytest.approx(0.8)
    # the description plus the obstacle that came without a position
    assert scene.free_text == "Two cylinders and a person on a white floor., shopping cart"
    assert "```json" in scene.raw_response


def test_text_parts_and_pointing_replies(endpoint):
    endpoint.reply_with("openai_parts_reply.json")
    scene = reader_for(endpoint).read(image())
    assert scene.class_texts == ("trolley", "gate")
    assert scene.objects[1].position_px == pytest.approx((0.9 * W - 0.5, 0.2 * H - 0.5))
    endpoint.reply_with("openai_points_reply.json")
    scene = reader_for(endpoint).read(image())
    assert scene.class_texts == ("poles", "poles", "man")
    assert scene.free_text == "poles and a man"


def test_free_text_reply_has_no_objects(endpoint):
    endpoint.reply_with("openai_text_reply.json")
    scene = reader_for(endpoint).read(image())
    assert scene.objects == ()
    assert "office chair" in scene.free_text


def test_downscaled_image_pixel_answers_map_back_to_the_original(endpoint):
    content = json.dumps([{"name": "chair", "x": 49.5, "y": 24.5}])  # centre of the 100 x 50 image sent
    endpoint.body = json.dumps({"choices": [{"message": {"content": content}}]}).encode()
    reader = reader_for(endpoint, max_image_side_px=100, coordinates="pixels")
    scene = reader.read(image(400, 200))
    sent = Image.open(
        io.BytesIO(
            base64.b64decode(
                endpoint.requests[-1]["body"]["messages"][0]["content"][1]["image_url"]["url"].split(",", 1)[
                    1
                ]
            )
        )
    )
    assert sent.size == (100, 50)
    assert scene.objects[0].position_px == pytest.approx((199.5, 99.5))  # centre of the 400 x 200 original


def test_http_error_is_reported_with_status_but_not_the_body(endpoint):
    endpoint.status = 404
    endpoint.reply_with("openai_error_reply.json")
    with pytest.raises(ImpedanceDiffusionError, match=r"HTTP 404 Not Found") as info:
        reader_for(endpoint).read(image())
    assert "local-vlm" not in str(info.value)  # the server's words may echo the key: never printed


def test_timeout(endpoint):
    endpoint.reply_with("openai_text_reply.json")
    endpoint.delay_s = 1.0
    start = time.perf_counter()
    with pytest.raises(ImpedanceDiffusionError, match="did not answer within 0.2 s"):
        reader_for(endpoint, timeout_s=0.2).read(image())
    assert time.perf_counter() - start < 0.9


def test_response_size_limit(endpoint):
    content = "a chair " * 2000
    endpoint.body = json.dumps({"choices": [{"message": {"content": content}}]}).encode()
    with pytest.raises(ImpedanceDiffusionError, match="max_response_bytes=1000"):
        reader_for(endpoint, max_response_bytes=1000).read(image())
    assert "a chair" in reader_for(endpoint, max_response_bytes=len(endpoint.body)).read(image()).free_text


def test_malformed_replies(endpoint):
    endpoint.reply_with("openai_malformed_reply.json")
    with pytest.raises(ImpedanceDiffusionError, match=r"choices\[0\]"):
        reader_for(endpoint).read(image())
    endpoint.body = b"<html>bad gateway</html>"
    with pytest.raises(ImpedanceDiffusionError, match="not JSON"):
        reader_for(endpoint).read(image())
    with pytest.raises(ImpedanceDiffusionError, match="not text"):
        message_text({"choices": [{"message": {"content": 42}}]})


def test_unreachable_server():
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]  # closed again when the block ends: nothing listens there
    reader = OpenAICompatReader(
        OpenAICompatConfig(base_url=f"http://127.0.0.1:{port}", model="m", timeout_s=2)
    )
    with pytest.raises(ImpedanceDiffusionError, match="cannot reach"):
        reader.read(image())


def test_config_validation_and_secret_not_in_repr():
    for kwargs, field in [
        ({"base_url": "file:///etc/passwd"}, "base_url"),
        ({"base_url": "localhost:8000"}, "base_url"),
        ({"timeout_s": 0}, "timeout_s"),
        ({"max_response_bytes": 0}, "max_response_bytes"),
        ({"coordinates": "inches"}, "coordinates"),
        ({"image_format": "gif"}, "image_format"),
        ({"temperature": -1}, "temperature"),
        ({"max_image_side_px": 4}, "max_image_side_px"),
    ]:
        kwargs = {"base_url": "http://localhost:8000", "model": "m", **kwargs}
        with pytest.raises(ConfigError, match=field):
            OpenAICompatConfig(**kwargs)
    config = OpenAICompatConfig(base_url="https://example.invalid/v1/", model="m", api_key="sk-secret")
    assert "sk-secret" not in repr(config)
    assert config.endpoint == "https://example.invalid/v1/chat/completions"
