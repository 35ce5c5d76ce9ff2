"""Tiny Chrome DevTools Protocol driver (aiohttp only) to click through the MLflow UI.

usage: python cdp.py URL OUT_PREFIX [ACTION ...]
  ACTION: click:TEXT   click the innermost visible element whose text is exactly TEXT
          clicksel:CSS click the first element matching CSS selector
          wait:SECONDS
          shot:NAME    screenshot to OUT_PREFIX-NAME.png
          url          print current location
"""

import asyncio
import base64
import json
import shutil
import subprocess
import sys
import tempfile

import aiohttp

PORT = 9333


async def main(url, prefix, actions):
    profile = tempfile.mkdtemp(prefix="cdp-chrome.")
    proc = subprocess.Popen(
        [
            "chromium",
            "--headless=new",
            "--no-sandbox",
            "--disable-gpu",
            "--window-size=1600,1000",
            f"--remote-debugging-port={PORT}",
            "--remote-debugging-address=127.0.0.1",
            f"--user-data-dir={profile}",
            "about:blank",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        async with aiohttp.ClientSession() as s:
            for _ in range(50):
                try:
                    async with s.get(f"http://127.0.0.1:{PORT}/json") as r:
                        targets = await r.json()
                    pages = [t for t in targets if t["type"] == "page"]
                    if pages:
                        break
                except Exception:
                    pass
                await asyncio.sleep(0.2)
            ws = await s.ws_connect(pages[0]["webSocketDebuggerUrl"], max_msg_size=0)
            n = 0

            async def call(method, **params):
                nonlocal n
                n += 1
                my = n
                await ws.send_str(json.dumps({"id": my, "method": method, "params": params}))
                while True:
                    msg = json.loads((await ws.receive()).data)
                    if msg.get("id") == my:
                        if "error" in msg:
                            raise RuntimeError(msg["error"])
                        return msg.get("result", {})

            async def js(expr):
                r = await call("Runtime.evaluate", expression=expr, returnByValue=True, awaitPromise=True)
                return r.get("result", {}).get("value")

            await call("Page.enable")
            await call("Page.navigate", url=url)
            await asyncio.sleep(6)
            for a in actions:
                kind, _, arg = a.partition(":")
                if kind == "wait":
                    await asyncio.sleep(float(arg))
                elif kind == "click":
                    res = await js(
                        "(() => { const t = ARG; const all = [...document.querySelectorAll('*')]"
                        ".filter(e => e.offsetParent !== null && e.textContent.trim() === t);"
                        " const inner = all.filter(e => !all.some(o => o !== e && e.contains(o)));"
                        " if (!inner.length) return 'NOT FOUND';"
                        " const el = inner[0]; const r = el.getBoundingClientRect();"
                        " return [r.x + r.width/2, r.y + r.height/2, el.tagName]; })()".replace("ARG", json.dumps(arg))
                    )
                    print("click", arg, "->", res)
                    if isinstance(res, list):
                        for typ in ("mousePressed", "mouseReleased"):
                            await call(
                                "Input.dispatchMouseEvent", type=typ, x=res[0], y=res[1], button="left", clickCount=1
                            )
                    await asyncio.sleep(3)
                elif kind == "clicksel":
                    res = await js(
                        "(() => { const el = document.querySelector(ARG); if (!el) return 'NOT FOUND';"
                        " const r = el.getBoundingClientRect();"
                        " return [r.x + r.width/2, r.y + r.height/2]; })()".replace("ARG", json.dumps(arg))
                    )
                    print("clicksel", arg, "->", res)
                    if isinstance(res, list):
                        for typ in ("mousePressed", "mouseReleased"):
                            await call(
                                "Input.dispatchMouseEvent", type=typ, x=res[0], y=res[1], button="left", clickCount=1
                            )
                    await asyncio.sleep(3)
                elif kind == "shot":
                    r = await call("Page.captureScreenshot", format="png")
                    path = f"{prefix}-{arg}.png"
                    open(path, "wb").write(base64.b64decode(r["data"]))
                    print("shot", path)
                elif kind == "js":
                    print("js", await js(arg))
                elif kind == "url":
                    print("url", await js("location.href"))
                elif kind == "text":
                    print("text", (await js("document.body.innerText"))[:3000])
                else:
                    print("?", a)
            await ws.close()
    finally:
        proc.terminate()
        proc.wait(timeout=10)
        shutil.rmtree(profile, ignore_errors=True)


if __name__ == "__main__":
    asyncio.run(main(sys.argv[1], sys.argv[2], sys.argv[3:]))
