"""Opens the coordinator's status page in headless Chromium (Debian's
chromium + chromium-driver, through Selenium), follows a render to 100 %,
and checks that the page's image element shows the final image (pixel for
pixel against the --png preview) and that the worker table lists every
worker. Saves a screenshot taken mid-render.

Run by docs/bench/status_browser.sh, which starts the render."""
import sys, time, base64, io
from selenium import webdriver
from selenium.webdriver.chrome.service import Service
from PIL import Image

url, final_png, workers, shot = sys.argv[1], sys.argv[2], sys.argv[3].split(","), sys.argv[4]
opts = webdriver.ChromeOptions()
for a in ["--headless=new", "--no-sandbox", "--disable-gpu", "--window-size=1000,760"]:
    opts.add_argument(a)
driver = webdriver.Chrome(service=Service("/usr/bin/chromedriver"), options=opts)
try:
    driver.get(url)
    t0, shot_taken = time.time(), False
    while True:
        pct = float(driver.execute_script("return document.body.dataset.percent || 0"))
        phase = driver.execute_script("return document.body.dataset.phase || ''")
        if not shot_taken and phase in ("pass", "render") and 40 <= pct < 100:
            time.sleep(0.6)  # let the image of this progress load
            driver.save_screenshot(shot)
            shot_taken = True
            print(f"screenshot at {pct:.0f} % -> {shot}")
        if driver.execute_script("return document.body.dataset.done === '1'"):
            break
        if time.time() - t0 > 120:
            sys.exit("FAILED: the page never reached 100 %")
        time.sleep(0.2)
    print(f"page reached 100 % after {time.time() - t0:.1f} s")
    time.sleep(1.0)  # the last image.png request
    # the <img> as the browser decoded it, read back through a canvas
    data_url = driver.execute_script("""
        const img = document.getElementById('image');
        if (!img.complete || img.naturalWidth === 0) return null;
        const c = document.createElement('canvas');
        c.width = img.naturalWidth; c.height = img.naturalHeight;
        c.getContext('2d').drawImage(img, 0, 0);
        return c.toDataURL('image/png');""")
    if data_url is None:
        sys.exit("FAILED: the image element shows nothing")
    shown = Image.open(io.BytesIO(base64.b64decode(data_url.split(",")[1]))).convert("RGB")
    final = Image.open(final_png).convert("RGB")
    if shown.size != final.size or shown.tobytes() != final.tobytes():
        sys.exit(f"FAILED: the page shows a {shown.size} image that is not the final {final.size} render")
    print(f"the image element shows the final {final.size[0]}x{final.size[1]} image, pixel for pixel")
    table = driver.find_element("id", "workers").text
    missing = [w for w in workers if w not in table]
    if missing:
        sys.exit(f"FAILED: the worker table lacks {missing}:\n{table}")
    print("the worker table lists " + ", ".join(workers))
    if not shot_taken:
        sys.exit("FAILED: no mid-render screenshot (the render was too fast)")
    print("all checks passed")
finally:
    driver.quit()
