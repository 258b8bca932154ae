#!/usr/bin/env node
// Opens a page (a file or a URL) in headless Chromium and reports, as one JSON object on
// stdout, what a person would see: the console errors and uncaught exceptions, element
// counts for CSS selectors, and how much of a screenshot is drawn (pixels that differ
// from the page's background colour) and, with --interval-ms, how much changed between
// two screenshots (an animation plays). The C++ tests assert on these numbers.
//
//   node check_page.js --page FILE|URL [--screenshot OUT.png] [--count SELECTOR]...
//                      [--wait-ms 500] [--interval-ms N] [--viewport 800x600]
//
// The browser is $CHROMIUM, else Debian's /usr/bin/chromium.
'use strict';
const fs = require('fs');
const path = require('path');
const { launchBrowser, openPage, pixelStats } = require('./browser_tools');

function parseArgs(argv) {
  const args = { counts: [], waitMs: 500, intervalMs: 0, viewport: { width: 800, height: 600 } };
  for (let i = 0; i < argv.length; i += 2) {
    const [key, value] = [argv[i], argv[i + 1]];
    if (value === undefined) throw new Error(`${key}: missing value`);
    if (key === '--page') args.page = value;
    else if (key === '--screenshot') args.screenshot = value;
    else if (key === '--count') args.counts.push(value);
    else if (key === '--wait-ms') args.waitMs = Number(value);
    else if (key === '--interval-ms') args.intervalMs = Number(value);
    else if (key === '--viewport') {
      const [width, height] = value.split('x').map(Number);
      args.viewport = { width, height };
    } else throw new Error(`unknown option ${key}`);
  }
  if (!args.page) throw new Error('--page is required');
  return args;
}

async function main() {
  const args = parseArgs(process.argv.slice(2));
  const url = /^[a-z]+:\/\//.test(args.page) ? args.page : 'file://' + path.resolve(args.page);
  const browser = await launchBrowser();
  try {
    const report = { url, counts: {} };
    const page = await openPage(browser, url, args.viewport, report);
    await page.waitForTimeout(args.waitMs);
    const first = await page.screenshot({ fullPage: false });
    let second = null;
    if (args.intervalMs > 0) {
      await page.waitForTimeout(args.intervalMs);
      second = await page.screenshot({ fullPage: false });
    }
    for (const selector of args.counts) report.counts[selector] = await page.locator(selector).count();
    if (args.screenshot) fs.writeFileSync(args.screenshot, first);
    const blank = await browser.newPage();
    Object.assign(report, await pixelStats(blank, first, second));
    process.stdout.write(JSON.stringify(report) + '\n');
  } finally {
    await browser.close();
  }
}

main().catch((error) => {
  process.stderr.write(`check_page: ${error.message}\n`);
  process.exit(1);
});
