'use strict';
// What the page checks (check_page.js, studio_check.js) share: starting headless
// Chromium ($CHROMIUM, else Debian's /usr/bin/chromium), opening a page while recording
// its console errors and uncaught exceptions, and screenshot statistics.
const { chromium } = require('playwright-core');

function launchBrowser() {
  return chromium.launch({
    executablePath: process.env.CHROMIUM || '/usr/bin/chromium',
    args: ['--no-sandbox', '--use-gl=swiftshader', '--enable-unsafe-swiftshader'],
  });
}

// A new page of `browser` at `url`; report.console_errors, .page_errors and .status fill in.
async function openPage(browser, url, viewport, report) {
  const page = await browser.newPage({ viewport });
  report.console_errors = [];
  report.page_errors = [];
  page.on('console', (message) => {
    if (message.type() === 'error') report.console_errors.push(message.text());
  });
  page.on('pageerror', (error) => report.page_errors.push(String(error)));
  const response = await page.goto(url, { waitUntil: 'load' });
  report.status = response ? response.status() : null;
  return page;
}

// The fractions of pixels unlike the background (the most common colour of the first
// screenshot) and unlike the second screenshot, computed by the browser's own PNG decoder.
async function pixelStats(page, first, second) {
  return page.evaluate(async ([a, b]) => {
    const decode = async (base64) => {
      const image = new Image();
      image.src = 'data:image/png;base64,' + base64;
      await image.decode();
      const canvas = document.createElement('canvas');
      canvas.width = image.width;
      canvas.height = image.height;
      const context = canvas.getContext('2d');
      context.drawImage(image, 0, 0);
      return context.getImageData(0, 0, image.width, image.height).data;
    };
    const pixels = await decode(a);
    const histogram = new Map();
    for (let i = 0; i < pixels.length; i += 4) {
      const colour = (pixels[i] << 16) | (pixels[i + 1] << 8) | pixels[i + 2];
      histogram.set(colour, (histogram.get(colour) || 0) + 1);
    }
    let background = 0;
    let most = -1;
    for (const [colour, n] of histogram) if (n > most) [background, most] = [colour, n];
    const count = pixels.length / 4;
    const result = { drawn_fraction: 1 - most / count, colours: histogram.size };
    if (b) {
      const later = await decode(b);
      let changed = 0;
      for (let i = 0; i < pixels.length; i += 4)
        if (pixels[i] !== later[i] || pixels[i + 1] !== later[i + 1] || pixels[i + 2] !== later[i + 2]) ++changed;
      result.changed_fraction = changed / count;
    }
    return result;
  }, [first.toString('base64'), second ? second.toString('base64') : null]);
}

module.exports = { launchBrowser, openPage, pixelStats };
