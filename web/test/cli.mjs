// What the Node scripts of the web build share: their command-line options and the headless
// Chromium they drive (WebGL2 through SwiftShader, as on a machine without a GPU).

const args = process.argv.slice(2);

/// The value after `--name`, or `def`.
export const opt = (name, def) => {
  const i = args.indexOf(`--${name}`);
  return i >= 0 ? args[i + 1] : def;
};

/// Whether `--name` was given.
export const flag = (name) => args.includes(`--${name}`);

/// Debian's Chromium unless `--chromium PATH` or `CHROMIUM` says otherwise.
export const chromiumPath = () => opt("chromium", process.env.CHROMIUM || "/usr/bin/chromium");

/// WebGL2 through SwiftShader (no GPU on CI); no sandbox when run as root in a container.
export const CHROMIUM_ARGS = ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist", "--disable-dev-shm-usage"];
