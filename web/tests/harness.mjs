// harness.mjs — what every browser script here shares: its arguments, the Chromium it drives
// (headless, through playwright-core), a timed log, the current step that every failure names,
// checks and waits, and the run itself (exit 1 with the failed check's message, 0 when all
// passed). Used by browser.mjs, replay.mjs and odometry.mjs (panel.mjs gets its helpers from
// browser.mjs).

import { chromium } from 'playwright-core';
import { existsSync, mkdirSync } from 'node:fs';

export const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
export const dist = (a, b) => Math.hypot(a[0] - b[0], a[1] - b[1], a[2] - b[2]);

export class Harness {
  /**
   * Reads the script's arguments (exit 2 with the usage when one is missing) and finds Chromium
   * (`CHROMIUM`, else /usr/bin/chromium; exit 3 naming what to install when it is not there).
   * @param {string} script its path, for the usage line @param {string[]} names its arguments
   */
  constructor(script, names) {
    this.args = process.argv.slice(2);
    if (this.args.length < names.length || names.some((_, i) => !this.args[i])) {
      console.error(`usage: node ${script} ${names.map((n) => `<${n}>`).join(' ')}`);
      process.exit(2);
    }
    this.executablePath = process.env.CHROMIUM || '/usr/bin/chromium';
    if (!existsSync(this.executablePath)) {
      console.error(`Chromium not found at ${this.executablePath}: install it (apt-get install -y chromium) or set CHROMIUM`);
      process.exit(3);
    }
    this.started = Date.now();
    /** What the script is checking now: every failure message starts with it. */
    this.step = 'start';
    this.log = (msg) => console.log(`[${((Date.now() - this.started) / 1000).toFixed(1).padStart(5)} s] ${msg}`);
    this.check = (cond, msg) => { if (!cond) throw new Error(`${this.step}: ${msg}`); };
    this.until = async (page, fn, arg, what, timeout = 8000) => {
      try {
        await page.waitForFunction(fn, arg, { timeout, polling: 50 });
      } catch {
        throw new Error(`${this.step}: timed out after ${timeout} ms waiting for ${what}`);
      }
    };
  }

  /** Creates `dir` (with its parents) for screenshots. */
  artifacts(dir) {
    mkdirSync(dir, { recursive: true });
    return dir;
  }

  /**
   * Launches headless Chromium, runs `body(browser)`, closes the browser and exits: 1 with the
   * failure's message (prefixed by `failPrefix`), or after logging `passed`.
   */
  async run(body, passed, failPrefix = '') {
    const browser = await chromium.launch({
      executablePath: this.executablePath,
      headless: true,
      args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
        '--disable-background-networking', '--disable-component-update', '--disable-sync', '--enable-unsafe-swiftshader'],
    });
    let failed = null;
    try {
      await body(browser);
    } catch (e) {
      failed = e;
    } finally {
      await browser.close();
    }
    if (failed) {
      console.error(`${failPrefix}${failed.message}`);
      process.exit(1);
    }
    this.log(passed);
  }
}
