"""``rtsceres view`` and the live-view and log options of ``rtsceres serve``.

  rtsceres view MODEL.json --scene SCENE.json [--at 127.0.0.1:8080]   a model in its scene
  rtsceres view --preset plt300 --scene SCENE.json                     a virtual instrument
  rtsceres serve ... --viewer 127.0.0.1:8080 --log run.mcap            watch and record a session
  rtsceres to-mcap rec.csv --model MODEL.json --out rec.mcap           a recording as MCAP

The page is served on loopback unless another host is named (docs/live-view.md).
"""

from __future__ import annotations

import os
import signal
import threading

__all__ = ["add_view_parser", "add_mcap_parser", "add_serve_view_options", "attach_to_server"]


def _address(text: str, option: str):
    from rtsceres.geocom.server import parse_tcp_address

    try:
        return parse_tcp_address(text)
    except ValueError as error:
        raise ValueError(f"{option} {error}") from None


def add_serve_view_options(p) -> None:
    """--viewer and --log of ``serve``."""
    p.add_argument("--viewer", metavar="HOST:PORT",
                   help="serve a live 3D view of the instrument at http://HOST:PORT/ (e.g. 127.0.0.1:8080)")
    p.add_argument("--log", metavar="FILE.mcap",
                   help="record the session (requests, joint states, transforms, points, images) as MCAP, "
                        "written when the server stops")


def attach_to_server(server, args):
    """The live view and session log that serve's options ask for; returns a function that closes them."""
    closers = []
    try:
        if getattr(args, "log", None):
            from rtsceres.viewer.session_log import SessionLog

            if not args.log.endswith(".mcap"):
                raise ValueError(f"--log {args.log}: a session log is an .mcap file")
            log = SessionLog(server, args.log, overwrite=args.overwrite)
            closers.append(log.close)
            print(f"logging the session to {args.log} (written when the server stops)", flush=True)
        if getattr(args, "viewer", None):
            from rtsceres.viewer.live_view import LiveView

            host, port = _address(args.viewer, "--viewer")
            view = LiveView.for_server(server, host=host, port=port)
            closers.append(view.close)
            print(f"live view at {view.url}", flush=True)
    except BaseException:
        for close in reversed(closers):
            close()
        raise

    def close():
        for c in reversed(closers):
            c()
    return close


def _view(args, instrument_of) -> int:
    import rtsceres
    from rtsceres.scene.scene_file import load_scene

    if args.model:
        instrument = rtsceres.ModelRTS(rtsceres.load_model(args.model), name=os.path.basename(args.model))
    else:
        instrument = instrument_of.instrument(args)
    scene = load_scene(args.scene) if args.scene else getattr(instrument, "scene", None)
    from rtsceres.viewer.live_view import LiveView

    host, port = _address(args.at, "--at")
    stop = threading.Event()
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _terminate) if main_thread else None   # SIGTERM stops like Ctrl-C
    try:
        with LiveView(instrument, scene, host=host, port=port) as view:
            print(f"live view of {getattr(instrument, 'name', 'the model')} at {view.url} (Ctrl-C stops)",
                  flush=True)
            try:
                while not stop.wait(0.5):
                    pass
            except KeyboardInterrupt:
                pass
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    print("stopped the live view")
    return 0


def _terminate(signum, frame):
    raise KeyboardInterrupt(f"signal {signum}")


def _recording_to_mcap(args) -> int:
    import rtsceres
    from rtsceres.files.mcap_runs import recording_to_mcap

    if not args.out.endswith(".mcap"):
        raise ValueError(f"--out {args.out}: an MCAP file ends in .mcap")
    recording = rtsceres.Recording.load_csv(args.recording) if args.recording.endswith(".csv") \
        else rtsceres.Recording.load_npz(args.recording)
    model = rtsceres.load_model(args.model) if args.model else None
    recording_to_mcap(recording, args.out, model=model, overwrite=args.overwrite)
    print(f"wrote {recording.n_positions} positions of {args.recording} to {args.out}")
    return 0


def add_view_parser(sub, add_instrument, instrument_of) -> None:
    p = sub.add_parser("view", help="a live 3D view of a model or virtual instrument in its scene (browser)")
    p.add_argument("model", nargs="?", help="model file (.json); default: the virtual instrument of --preset etc.")
    p.add_argument("--scene", help="scene file (JSON): surfaces, prisms and targets to show")
    p.add_argument("--at", default="127.0.0.1:8080", metavar="HOST:PORT",
                   help="where the page is served (default 127.0.0.1:8080; port 0: any free one)")
    add_instrument(p)
    p.set_defaults(func=lambda args: _view(args, instrument_of), angle_unit="rad")


def add_mcap_parser(sub) -> None:
    p = sub.add_parser("to-mcap", help="a calibration recording (.csv or .npz) as MCAP (ROS 2 messages)")
    p.add_argument("recording", help="recording file (.csv or .npz)")
    p.add_argument("--out", required=True, help="the MCAP file to write (.mcap)")
    p.add_argument("--model", help="model file (.json) whose links go on /tf")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --out file")
    p.set_defaults(func=_recording_to_mcap)
