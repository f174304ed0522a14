"""The model zoo against a small HTTP server on 127.0.0.1 (bounded: it stops with the test),
the manual-download path, offline and bad-hash errors, and the --segmenter / --embedder
resolver."""

import dataclasses
import hashlib
import http.server
import socket
import threading

import pytest
import torch

from motskit.app import zoo
from motskit.cli.main import main
from tests.models.pointtrack.test_convert_pointtrack import published_embedder_state, published_se_state


@pytest.fixture
def server(tmp_path):
    """Serves tmp_path/www on 127.0.0.1 (a free port) until the test ends."""
    www = tmp_path / "www"
    www.mkdir()

    class Handler(http.server.SimpleHTTPRequestHandler):
        def __init__(self, *a, **kw):
            super().__init__(*a, directory=str(www), **kw)

        def log_message(self, *a):
            pass

    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    httpd.timeout = 5
    t = threading.Thread(target=httpd.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True)
    t.start()
    try:
        yield www, f"http://127.0.0.1:{httpd.server_address[1]}"
    finally:
        httpd.shutdown()
        httpd.server_close()
        t.join(5)


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    return tmp_path / "cache" / "motskit" / "weights"


def _entry(name, url, sha=None, role="embedder", filename="PointTrack.pthCar"):
    return zoo.ZooEntry(name, role, "pointtrack", "car", "CC BY-NC 4.0", url, filename, "test", sha)


def _published(path, state):
    torch.save({"epoch": 1, "model_state_dict": state}, path)
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_download_verify_convert_and_resolve(server, cache, monkeypatch):
    www, base = server
    digest = _published(www / "PointTrack.pthCar", published_embedder_state())
    e = _entry("emb", f"{base}/PointTrack.pthCar", digest[:8])
    path = zoo.get("emb", progress=False, zoo=(e,))
    assert path == cache / "emb" / "emb.pt" and path.is_file()
    assert (cache / "emb" / "PointTrack.pthCar").read_bytes() == (www / "PointTrack.pthCar").read_bytes()
    from motskit.models.pointtrack import load_embedder

    assert load_embedder(path).points.layout == "pointtrack"
    # cached: no second download (the server file is gone)
    (www / "PointTrack.pthCar").unlink()
    assert zoo.get("emb", progress=False, zoo=(e,)) == path
    assert zoo.resolve_weights("emb", "embedder", progress=False, zoo=(e,)) == path
    with pytest.raises(zoo.ZooError, match="is a embedder, not a segmenter"):
        zoo.resolve_weights("emb", "segmenter", zoo=(e,))
    assert zoo.resolve_weights("bundled") == "bundled" and zoo.resolve_weights(str(path)) == path
    with pytest.raises(FileNotFoundError, match="not a zoo model"):
        zoo.resolve_weights("no-such-model", zoo=(e,))


def test_bad_hash_is_refused_and_removed(server, cache):
    www, base = server
    _published(www / "PointTrack.pthCar", published_embedder_state())
    e = _entry("emb", f"{base}/PointTrack.pthCar", "00000000")
    with pytest.raises(zoo.ZooError, match="does not start with 00000000"):
        zoo.get("emb", progress=False, zoo=(e,))
    assert not (cache / "emb" / "PointTrack.pthCar").exists() and not (cache / "emb" / "emb.pt").exists()


def test_offline_is_a_clear_message(cache, monkeypatch, capsys):
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()  # nothing listens there now
    e = _entry("emb", f"http://127.0.0.1:{port}/PointTrack.pthCar")
    with pytest.raises(zoo.ZooError, match="cannot download .*offline.*--file PATH"):
        zoo.get("emb", progress=False, zoo=(e,))
    monkeypatch.setattr(zoo, "ZOO", (e,))
    assert main(["weights", "get", "emb", "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert "cannot download" in err and "Traceback" not in err


def test_manual_entry_prints_steps_and_takes_the_file(tmp_path, cache, capsys):
    assert main(["weights", "get", "pointtrack-se-car"]) == 1
    err = capsys.readouterr().err
    assert "drive.google.com/open?id=14Hn4ZztfjGUYEjVd-9FRNB5a-CtBkPXc" in err
    assert "motskit weights get pointtrack-se-car --file /path/to/best_seed_model.pthCar" in err
    f = tmp_path / "best_seed_model.pthCar"
    _published(f, published_se_state())
    assert main(["weights", "get", "pointtrack-se-car", "--file", str(f), "--no-progress"]) == 0
    out = capsys.readouterr().out.strip()
    assert out == str(cache / "pointtrack-se-car" / "pointtrack-se-car.pt")
    from motskit.models import load_segmenter

    assert load_segmenter(out).kind == "spatial_embeddings"
    # the embedder file given for the SE entry is refused
    g = tmp_path / "PointTrack.pthCar"
    _published(g, published_embedder_state())
    assert main(["weights", "get", "pointtrack-se-car", "--file", str(g), "--force"]) == 1
    assert "is a PointTrack embedder file" in capsys.readouterr().err


def test_list_shows_every_entry(capsys, cache):
    assert main(["weights", "list"]) == 0
    out = capsys.readouterr().out
    for e in zoo.ZOO:
        assert e.name in out and e.licence in out
    assert "solov2_light_r34_fpn_3x_coco_20220511_091839-e51659d3.pth" in out and "CC BY-NC 4.0" in out
    names = [e.name for e in zoo.ZOO]
    assert {"solov2-r50-coco", "solov2-light-r18-coco", "solov2-light-r34-coco", "pointtrack-se-car",
            "pointtrack-embedder-car"} <= set(names)
    assert all(dataclasses.is_dataclass(e) for e in zoo.ZOO)
