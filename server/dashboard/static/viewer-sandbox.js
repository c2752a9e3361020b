// Runs first in viser's client page, which the dashboard embeds as a sandboxed iframe (an opaque origin in its
// own renderer process). Two things that page needs are not allowed there; give it working stand-ins.
(function () {
  "use strict";
  // 1. localStorage / sessionStorage throw in an opaque origin: keep the client's settings in memory instead.
  function memoryStorage() {
    var m = new Map();
    return {
      getItem: function (k) { return m.has(String(k)) ? m.get(String(k)) : null; },
      setItem: function (k, v) { m.set(String(k), String(v)); },
      removeItem: function (k) { m.delete(String(k)); },
      clear: function () { m.clear(); },
      key: function (i) { return Array.from(m.keys())[i] || null; },
      get length() { return m.size; },
    };
  }
  ["localStorage", "sessionStorage"].forEach(function (name) {
    try { window[name].getItem("probe"); } catch (e) {
      Object.defineProperty(window, name, { value: memoryStorage(), configurable: true });
    }
  });
  // 2. Module workers from blob: URLs fail to load in an opaque origin, and viser's websocket runs in one. Its
  // source uses no module syntax beyond revoking its own URL, so it runs as a classic worker.
  var RealWorker = window.Worker;
  var PRELUDE = "URL.revokeObjectURL(import.meta.url);";
  function SandboxWorker(url, options) {
    if (options && options.type === "module" && String(url).indexOf("blob:") === 0) {
      try {
        var xhr = new XMLHttpRequest();
        xhr.open("GET", url, false);
        xhr.send();
        var src = xhr.responseText;
        if (src.indexOf(PRELUDE) === 0) src = src.slice(PRELUDE.length);
        if (src.indexOf("import.meta") < 0) {
          var classic = URL.createObjectURL(new Blob([src], { type: "text/javascript" }));
          return new RealWorker(classic, { name: options.name });
        }
      } catch (e) { /* fall through to the module worker */ }
    }
    return new RealWorker(url, options);
  }
  SandboxWorker.prototype = RealWorker.prototype;
  window.Worker = SandboxWorker;
})();
