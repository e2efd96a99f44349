"""Client for comand's control socket (docs/comanctl.md, "Protocol"), standard library only.

    from comand_client import Client
    with Client() as c:                      # $COMAND_SOCKET, else /run/comand/comand.sock
        print(c.status()["state"])
        c.walk(vx=0.2)
        c.gains_set({"gait.swing_clearance_m": 0.05})
        c.stop()

Requests are newline-delimited JSON objects {"cmd", "args", "id"}; each answer is one line
{"ok": true, "result": {...}, "id"} or {"ok": false, "error": {"code", "message"}, "id"}.
Errors: RemoteError (the daemon refused: .code, .message, like comanctl's exit 1) and
ClientError (cannot connect, timeout, connection closed, malformed answer: comanctl's exit 3).
"""

import json
import os
import socket
import time

__all__ = ["Client", "ClientError", "RemoteError", "default_socket_path"]

DEFAULT_SOCKET = "/run/comand/comand.sock"


def default_socket_path():
    """$COMAND_SOCKET when set and not empty, else /run/comand/comand.sock."""
    return os.environ.get("COMAND_SOCKET") or DEFAULT_SOCKET


class ClientError(Exception):
    """The daemon could not be reached or answered something that is not a valid response."""


class RemoteError(Exception):
    """The daemon answered ok: false. code is one of the protocol's error codes."""

    def __init__(self, code, message):
        super().__init__(f"{code}: {message}")
        self.code = code
        self.message = message


class Client:
    """One connection to comand, opened on the first request and kept; reopened after a ClientError.

    timeout_s bounds each whole request (connect, send, answer)."""

    def __init__(self, socket_path=None, timeout_s=2.0):
        self.socket_path = str(socket_path) if socket_path is not None else default_socket_path()
        self.timeout_s = float(timeout_s)
        self._sock = None
        self._buffer = b""
        self._next_id = 1

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        if self._sock is not None:
            self._sock.close()
        self._sock = None
        self._buffer = b""

    def _connect(self, deadline):
        if self._sock is not None:
            return
        s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        s.settimeout(max(deadline - time.monotonic(), 0.001))
        try:
            s.connect(self.socket_path)
        except socket.timeout:
            s.close()
            raise ClientError(f"timed out connecting to {self.socket_path} "
                              "(comand is not accepting connections)") from None
        except OSError as e:
            s.close()
            hint = ""
            if isinstance(e, (FileNotFoundError, ConnectionRefusedError)):
                hint = " — is comand running?"
            elif isinstance(e, PermissionError):
                hint = " — is your user in the socket's group?"
            raise ClientError(f"cannot connect to {self.socket_path}: {e.strerror}{hint}") from None
        self._sock = s

    def request(self, cmd, args=None):
        """Sends one request; returns the whole response object (checked for shape)."""
        deadline = time.monotonic() + self.timeout_s
        request_id = self._next_id
        self._next_id += 1
        line = json.dumps({"cmd": cmd, "args": args or {}, "id": request_id},
                          allow_nan=False).encode() + b"\n"
        try:
            self._connect(deadline)
            self._sock.settimeout(max(deadline - time.monotonic(), 0.001))
            self._sock.sendall(line)
            while b"\n" not in self._buffer:
                self._sock.settimeout(max(deadline - time.monotonic(), 0.001))
                chunk = self._sock.recv(65536)
                if not chunk:
                    raise ClientError(f"comand closed the connection on {self.socket_path} "
                                      "without answering")
                self._buffer += chunk
        except socket.timeout:
            self.close()
            raise ClientError(f"no response from comand on {self.socket_path} within "
                              f"{round(self.timeout_s * 1000)} ms") from None
        except ClientError:
            self.close()
            raise
        except OSError as e:
            self.close()
            raise ClientError(f"{self.socket_path}: {e.strerror or e}") from None
        answer, _, self._buffer = self._buffer.partition(b"\n")
        try:
            response = json.loads(answer)
        except ValueError as e:
            self.close()
            raise ClientError(f"malformed response from {self.socket_path}: not JSON ({e})") from None
        problem = _check_response(response, request_id)
        if problem:
            self.close()
            raise ClientError(f"malformed response from {self.socket_path}: {problem}")
        return response

    def call(self, cmd, args=None):
        """Sends one request; returns its result object, or raises RemoteError."""
        response = self.request(cmd, args)
        if not response["ok"]:
            raise RemoteError(response["error"]["code"], response["error"]["message"])
        return response["result"]

    # The protocol's commands (docs/comanctl.md, "Commands").
    def status(self):
        return self.call("status")

    def walk(self, vx=0.0, vy=0.0, wz=0.0):
        return self.call("walk", {"vx": float(vx), "vy": float(vy), "wz": float(wz)})

    def stop(self):
        return self.call("stop")

    def estop(self):
        return self.call("estop")

    def reset(self):
        return self.call("reset")

    def bus(self):
        return self.call("bus")

    def log_level(self, level):
        return self.call("log_level", {"level": level})

    def gains_list(self, prefix=None):
        return self.call("gains_list", {} if prefix is None else {"prefix": prefix})["params"]

    def gains_get(self, name):
        return self.call("gains_get", {"name": name})

    def gains_set(self, values):
        """values: {name: number or bool}; all applied or none."""
        return self.call("gains_set", {"values": dict(values)})

    def gains_save(self, path=None):
        return self.call("gains_save", {} if path is None else {"path": os.path.abspath(path)})

    def gains_load(self, path):
        return self.call("gains_load", {"path": os.path.abspath(path)})


def _check_response(r, request_id):
    if not isinstance(r, dict):
        return "not a JSON object"
    if not isinstance(r.get("ok"), bool):
        return "no boolean 'ok'"
    if "id" in r and r["id"] != request_id:
        return f"id {r['id']!r} does not match the request's {request_id}"
    if r["ok"]:
        if not isinstance(r.get("result"), dict):
            return "no 'result' object"
    else:
        e = r.get("error")
        if not isinstance(e, dict) or not isinstance(e.get("code"), str) \
                or not isinstance(e.get("message"), str):
            return "no 'error' with string 'code' and 'message'"
    return None
