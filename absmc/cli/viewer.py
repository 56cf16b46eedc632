"""The replay of a command's runs: ``replay.html``, and with ``--viz`` or ``--open`` shown."""

from __future__ import annotations

from absmc.cli.signals import _stop


def _replay(args, robot, results, run):
    """Write replay.html into the open run folder ``run``; return the scene.

    The live viewer and the browser wait for the run folder to be in place (:func:`_serve`).
    """
    from absmc import viz

    shown = viz.replay(robot, list(results.values()),
                       title=f"absmc {args.command} {robot.name}")
    shown.write_html(run.path / "replay.html")
    shown.html_path = run.target / "replay.html"  # where it is once the run is in place
    return shown


def _serve(args, shown) -> None:
    """With --viz or --open: show the replay; with a live viewer, serve until Ctrl-C."""
    from absmc.viz.output import publish

    try:
        publish(shown, live=args.viz, open_browser=args.open)
        if shown.url:
            print(f"live Meshcat viewer at {shown.url} (Ctrl-C to stop)", flush=True)
            _stop.check()
            shown.wait()
    finally:
        shown.close()
