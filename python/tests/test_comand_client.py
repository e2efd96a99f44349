"""Tests of python/comand_client against a fake daemon on a Unix socket (ctest python_comand_client).

With COMAND_BIN set (ctest sets it to build/bin) the last test also runs against a real comand
on the in-process simulator (config/comand/sim.yaml) and checks status, a gain round trip, a
refused request and the bus table."""

import json
import os
import pathlib
import socket
import subprocess
import sys
import tempfile
import threading
import time
import unittest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))
from comand_client import Client, ClientError, RemoteError, default_socket_path  # noqa: E402


class FakeDaemon:
    """Answers each request line with handler(request) -> response object (or raw bytes)."""

    def __init__(self, path, handler):
        self.path = path
        self.handler = handler
        self.requests = []
        self.server = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self.server.bind(path)
        self.server.listen(4)
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self):
        while True:
            try:
                conn, _ = self.server.accept()
            except OSError:
                return
            with conn:
                buf = b""
                while True:
                    try:
                        chunk = conn.recv(65536)
                    except OSError:
                        break
                    if not chunk:
                        break
                    buf += chunk
                    while b"\n" in buf:
                        line, _, buf = buf.partition(b"\n")
                        req = json.loads(line)
                        self.requests.append(req)
                        answer = self.handler(req)
                        if answer is None:
                            continue  # never answer
                        if isinstance(answer, bytes):
                            conn.sendall(answer)
                        else:
                            conn.sendall(json.dumps(answer).encode() + b"\n")

    def close(self):
        self.server.close()


def ok(req, result):
    return {"ok": True, "result": result, "id": req["id"]}


class ClientTest(unittest.TestCase):
    def setUp(self):
        self.dir = tempfile.TemporaryDirectory()
        self.path = os.path.join(self.dir.name, "comand.sock")
        self.fake = None

    def tearDown(self):
        if self.fake:
            self.fake.close()
        self.dir.cleanup()

    def serve(self, handler):
        self.fake = FakeDaemon(self.path, handler)

    def test_commands_send_the_protocol_requests(self):
        def handler(req):
            if req["cmd"] == "gains_list":
                return ok(req, {"params": [{"name": "wbc.w_sigma", "value": 1.0}]})
            return ok(req, {"state": "standing"})
        self.serve(handler)
        with Client(self.path) as c:
            self.assertEqual(c.status(), {"state": "standing"})
            c.walk(vx=0.2, wz=-0.3)
            c.stop()
            c.gains_set({"gait.swing_clearance_m": 0.05, "gait.step_timing_adaptation": True})
            self.assertEqual(c.gains_list("wbc."), [{"name": "wbc.w_sigma", "value": 1.0}])
            c.gains_load("relative/gains.yaml")
            c.log_level("debug")
        reqs = self.fake.requests
        self.assertEqual([r["cmd"] for r in reqs],
                         ["status", "walk", "stop", "gains_set", "gains_list", "gains_load", "log_level"])
        self.assertEqual([r["id"] for r in reqs], list(range(1, 8)))  # one connection, numbered
        self.assertEqual(reqs[1]["args"], {"vx": 0.2, "vy": 0.0, "wz": -0.3})
        self.assertEqual(reqs[3]["args"], {"values": {"gait.swing_clearance_m": 0.05,
                                                      "gait.step_timing_adaptation": True}})
        self.assertEqual(reqs[4]["args"], {"prefix": "wbc."})
        self.assertEqual(reqs[5]["args"], {"path": os.path.abspath("relative/gains.yaml")})

    def test_refusal_is_a_remote_error_with_code_and_message(self):
        self.serve(lambda req: {"ok": False, "id": req["id"],
                                "error": {"code": "wrong_state", "message": "walk: damping"}})
        with Client(self.path) as c, self.assertRaises(RemoteError) as cm:
            c.walk(vx=0.2)
        self.assertEqual(cm.exception.code, "wrong_state")
        self.assertEqual(cm.exception.message, "walk: damping")
        self.assertEqual(str(cm.exception), "wrong_state: walk: damping")

    def test_malformed_answers_are_client_errors(self):
        cases = [
            (b"not json\n", "not JSON"),
            (b"[1, 2]\n", "not a JSON object"),
            (b'{"result": {}}\n', "no boolean 'ok'"),
            (b'{"ok": true, "result": 3}\n', "no 'result' object"),
            (b'{"ok": false, "error": {"code": 1}}\n', "no 'error' with string"),
            (b'{"ok": true, "result": {}, "id": 99}\n', "id 99 does not match"),
        ]
        for raw, expect in cases:
            with self.subTest(raw=raw):
                self.serve(lambda req, raw=raw: raw)
                with Client(self.path) as c, self.assertRaises(ClientError) as cm:
                    c.status()
                self.assertIn("malformed response from " + self.path, str(cm.exception))
                self.assertIn(expect, str(cm.exception))
                self.fake.close()
                os.unlink(self.path)

    def test_no_daemon_and_timeout(self):
        with Client(self.path) as c, self.assertRaises(ClientError) as cm:
            c.status()
        self.assertEqual(str(cm.exception),
                         f"cannot connect to {self.path}: No such file or directory — is comand running?")
        self.serve(lambda req: None)  # accepts, never answers
        with Client(self.path, timeout_s=0.2) as c, self.assertRaises(ClientError) as cm:
            c.status()
        self.assertEqual(str(cm.exception), f"no response from comand on {self.path} within 200 ms")

    def test_nan_is_refused_before_sending(self):
        self.serve(lambda req: ok(req, {}))
        with Client(self.path) as c, self.assertRaises(ValueError):
            c.walk(vx=float("nan"))
        self.assertEqual(self.fake.requests, [])

    def test_default_socket_path(self):
        old = os.environ.pop("COMAND_SOCKET", None)
        try:
            self.assertEqual(default_socket_path(), "/run/comand/comand.sock")
            os.environ["COMAND_SOCKET"] = "/tmp/x.sock"
            self.assertEqual(default_socket_path(), "/tmp/x.sock")
            self.assertEqual(Client().socket_path, "/tmp/x.sock")
        finally:
            os.environ.pop("COMAND_SOCKET", None)
            if old is not None:
                os.environ["COMAND_SOCKET"] = old


@unittest.skipUnless(os.environ.get("COMAND_BIN"), "COMAND_BIN (the built programs) not set")
class LiveDaemonTest(unittest.TestCase):
    def test_against_comand_on_the_simulator(self):
        root = pathlib.Path(__file__).resolve().parents[2]
        with tempfile.TemporaryDirectory() as d:
            sock = os.path.join(d, "comand.sock")
            proc = subprocess.Popen(
                [os.path.join(os.environ["COMAND_BIN"], "comand"), "--config",
                 str(root / "config/comand/sim.yaml"), "--socket", sock, "--telemetry-dir",
                 os.path.join(d, "telemetry"), "--no-realtime", "--log-level", "warn"],
                cwd=root, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
            try:
                c = Client(sock, timeout_s=5.0)
                # Poll until the daemon has booted (any state but init); what follows works in
                # every later state, so an overloaded machine that damps does not matter.
                state = None
                while state in (None, "init"):
                    if proc.poll() is not None:
                        self.fail("comand exited: " + proc.stderr.read().decode())
                    try:
                        state = c.status()["state"]
                    except ClientError:
                        time.sleep(0.01)  # not listening yet: poll again
                self.assertIn(state, ("ready", "arming", "standing", "walking", "damping"))
                before = c.gains_get("gait.swing_clearance_m")["value"]
                c.gains_set({"gait.swing_clearance_m": before + 0.01})
                self.assertAlmostEqual(c.gains_get("gait.swing_clearance_m")["value"], before + 0.01)
                with self.assertRaises(RemoteError) as cm:
                    c.gains_get("gait.no_such_gain")
                self.assertEqual(cm.exception.code, "invalid_argument")
                self.assertIn("unknown parameter 'gait.no_such_gain'", cm.exception.message)
                self.assertTrue(any(b["name"] == "upper_1" for b in c.bus()["buses"]))
                c.close()
            finally:
                proc.terminate()
                proc.wait(timeout=30)
                proc.stderr.close()
            self.assertEqual(proc.returncode, 0)


if __name__ == "__main__":
    unittest.main()
