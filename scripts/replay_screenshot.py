"""Screenshot a replay.html in headless Chromium (Debian's ``chromium``).

Makes the README's UR5 picture::

    absmc track ur5 --out absmc-out/track-ur5
    python scripts/replay_screenshot.py absmc-out/track-ur5/replay.html docs/ur5_replay.png
"""

import argparse
import sys

from absmc.viz.headless import screenshot


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("html", help="replay.html written by absmc paper/track")
    parser.add_argument("png", help="where to write the screenshot")
    parser.add_argument("--size", default="1000x650", help="window size WxH in pixels")
    args = parser.parse_args()
    w, h = (int(x) for x in args.size.split("x"))
    if not screenshot(args.html, args.png, size=(w, h)):
        print("replay_screenshot: chromium not found or it wrote nothing "
              "(apt-get install -y chromium)", file=sys.stderr)
        return 1
    print(f"wrote {args.png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
