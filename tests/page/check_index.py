"""Opens the demo's out/index.html in headless Chromium (Debian's, driven by
Playwright), checks that it shows every picture of the demo and that each
image loaded, and saves a screenshot of the whole page.

    python tests/page/check_index.py OUT_DIR SCREENSHOT.png [--chromium /usr/bin/chromium]
"""

import argparse
import sys
from pathlib import Path

from playwright.sync_api import sync_playwright


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path)
    ap.add_argument("screenshot", type=Path)
    ap.add_argument("--chromium", default="/usr/bin/chromium")
    args = ap.parse_args()
    index = (args.out / "index.html").resolve()
    pictures = sorted(p.relative_to(args.out).as_posix() for p in args.out.rglob("*.png") if ".bin" not in p.parts)
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=args.chromium, args=["--no-sandbox"])
        page = browser.new_page(viewport={"width": 1400, "height": 1000})
        page.goto(index.as_uri(), wait_until="load")
        images = page.eval_on_selector_all(
            "img", "els => els.map(e => [e.getAttribute('src'), e.complete && e.naturalWidth > 0])"
        )
        commands = page.inner_text("h2:has-text('Commands') + pre")
        page.screenshot(path=str(args.screenshot), full_page=True)
        browser.close()
    shown = sorted(src for src, _ in images)
    broken = [src for src, ok in images if not ok]
    print(f"{index}: {len(images)} images, {len(broken)} broken, {len(commands.splitlines())} commands; "
          f"screenshot {args.screenshot}")
    problems = []
    if not images:
        problems.append("no image on the page")
    if broken:
        problems.append(f"images that did not load: {broken}")
    if shown != pictures:
        problems.append(f"the page shows {shown}, the demo wrote {pictures}")
    if "morphface register" not in commands:
        problems.append("the commands section lists no registration")
    for p in problems:
        print("FAIL:", p, file=sys.stderr)
    sys.exit(1 if problems else 0)


if __name__ == "__main__":
    main()
