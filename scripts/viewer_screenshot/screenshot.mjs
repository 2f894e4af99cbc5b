// Open a recorded bag with a layout in a Lichtblick web build in headless Chromium, seek,
// and save a screenshot; print the viewer's alerts (a user script that fails to compile
// or a topic the layout names but the bag lacks shows up there).
//
//   node screenshot.mjs APP_URL BAG_URL LAYOUT_URL OUT.png [RFC3339_TIME] [WAIT_S]
//
// The bag is read through the remote-file source (?ds=remote-file&ds.url=...), which
// needs a server that answers byte ranges (serve_range.py); the layout through
// ?layoutUrl=. WAIT_S (default 90) is how long the viewer gets to load the whole bag
// into its plots before the picture.
import puppeteer from "puppeteer-core";

const [appUrl, bagUrl, layoutUrl, out, time, waitS] = process.argv.slice(2);
if (!out) {
  console.error("usage: node screenshot.mjs APP_URL BAG_URL LAYOUT_URL OUT.png [TIME] [WAIT_S]");
  process.exit(2);
}
const sleep = (ms) => new Promise((resolve) => setTimeout(resolve, ms));
const browser = await puppeteer.launch({
  executablePath: process.env.CHROMIUM ?? "/usr/bin/chromium",
  headless: true,
  // software WebGL: the image panel draws with it and the machines have no GPU
  args: ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"],
  defaultViewport: { width: 1600, height: 1000 },
});
let failed = false;
try {
  const page = await browser.newPage();
  page.on("pageerror", (error) => {
    failed = true;
    console.log("page error:", String(error).slice(0, 500));
  });
  const query = new URLSearchParams({ ds: "remote-file", "ds.url": bagUrl, layoutUrl });
  if (time) {
    query.set("time", time);
  }
  await page.goto(`${appUrl}?${query}`, { waitUntil: "networkidle0", timeout: 180000 });
  await sleep(Number(waitS ?? 90) * 1000);
  const [alertsTab] = await page.$$("xpath/.//*[text()='Alerts']");
  if (alertsTab) {
    await alertsTab.click();
    await sleep(1000);
    // the sidebar's text: from its tab row ("Layouts" is the last tab) to the first panel
    const text = await page.evaluate(() => document.body.innerText);
    const start = text.indexOf("Layouts");
    const end = text.indexOf("left camera", start);
    console.log("alerts:\n" + text.slice(start + "Layouts".length, end > start ? end : start + 2000).trim());
  }
  const sidebar = await page.$("[data-testid=left-sidebar-button]");
  if (sidebar) {
    await sidebar.click();
  }
  await page.mouse.move(1, 999);
  await sleep(2000);
  await page.screenshot({ path: out });
  console.log(`wrote ${out}`);
} finally {
  await browser.close();
}
process.exit(failed ? 1 : 0);
