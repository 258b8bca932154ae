#!/usr/bin/env node
// Drives the live studio page (`motionstream serve`) in headless Chromium as a person
// would: types each instruction into the text box and presses Enter, waits until every
// one has been drawn, and reports as one JSON object on stdout what the page showed
// (window.studio: captions in the order shown, Enter-to-screen latencies, frames received
// and drawn), how far the skeleton moved, the console errors, and how much of a
// screenshot is drawn. With --interrupt, once the last instruction is on screen and
// --interrupt-after-ms have passed, it ticks the interrupt box and sends that text too,
// and reports the cuts the page received. The C++ test asserts on these numbers.
//
//   node studio_check.js --url URL --instruction TEXT [--instruction TEXT]...
//                        [--seconds S] [--interrupt TEXT [--interrupt-after-ms 1000]]
//                        [--screenshot OUT.png] [--timeout-ms 120000]
'use strict';
const fs = require('fs');
const { launchBrowser, openPage, pixelStats } = require('./browser_tools');

function parseArgs(argv) {
  const args = { instructions: [], seconds: '', timeoutMs: 120000, interrupt: null, interruptAfterMs: 1000 };
  for (let i = 0; i < argv.length; i += 2) {
    const [key, value] = [argv[i], argv[i + 1]];
    if (value === undefined) throw new Error(`${key}: missing value`);
    if (key === '--url') args.url = value;
    else if (key === '--instruction') args.instructions.push(value);
    else if (key === '--seconds') args.seconds = value;
    else if (key === '--screenshot') args.screenshot = value;
    else if (key === '--interrupt') args.interrupt = value;
    else if (key === '--interrupt-after-ms') args.interruptAfterMs = Number(value);
    else if (key === '--timeout-ms') args.timeoutMs = Number(value);
    else throw new Error(`unknown option ${key}`);
  }
  if (!args.url || !args.instructions.length) throw new Error('--url and --instruction are required');
  return args;
}

async function main() {
  const args = parseArgs(process.argv.slice(2));
  const browser = await launchBrowser();
  try {
    const report = {};
    const page = await openPage(browser, args.url, { width: 1000, height: 640 }, report);
    await page.waitForFunction(() => document.getElementById('status').textContent.startsWith('ready'));
    // What the page shows while an instruction is being generated, seen once.
    report.status_while_generating = null;
    const send = async (text) => {
      if (args.seconds) await page.fill('#seconds', args.seconds);
      await page.fill('#text', text);
      await page.press('#text', 'Enter');
    };
    for (const text of args.instructions) {
      await send(text);
      if (report.status_while_generating === null) {
        try {
          await page.waitForFunction(() => window.studio.generating !== null, null, { timeout: 5000 });
          report.status_while_generating = await page.textContent('#status');
        } catch (error) {
          report.status_while_generating = '(the first frames came before the page looked)';
        }
      }
    }
    const shown = (n) => page.waitForFunction((k) => Object.keys(window.studio.latencies_s).length >= k &&
                                                     window.studio.captions_shown.length >= k, n, { timeout: args.timeoutMs });
    await shown(args.instructions.length);
    if (args.interrupt !== null) {
      await page.waitForTimeout(args.interruptAfterMs);
      await page.check('#interrupt');
      await send(args.interrupt);
      await shown(args.instructions.length + 1);
    }
    await page.waitForTimeout(300);
    const shot = await page.screenshot();
    if (args.screenshot) fs.writeFileSync(args.screenshot, shot);
    Object.assign(report, await page.evaluate(() => {
      const s = window.studio, f = s.frames;
      // The largest distance any joint moved between the first frame and any other.
      let moved = 0;
      for (const frame of f)
        frame.forEach((p, j) => { moved = Math.max(moved, Math.hypot(p[0] - f[0][j][0], p[1] - f[0][j][1], p[2] - f[0][j][2])); });
      return { session: s.session, captions_shown: s.captions_shown, latencies_s: s.latencies_s, frames_received: s.frames_received,
               frames_held: s.base + f.length, cuts: s.cuts,
               frames_drawn: s.frames_drawn, largest_joint_travel_mm: moved,
               listed: Array.from(document.querySelectorAll('#instructions li')).map((li) => li.textContent) };
    }));
    Object.assign(report, await pixelStats(await browser.newPage(), shot, null));
    process.stdout.write(JSON.stringify(report) + '\n');
  } finally {
    await browser.close();
  }
}

main().catch((error) => {
  process.stderr.write(`studio_check: ${error.message}\n`);
  process.exit(1);
});
