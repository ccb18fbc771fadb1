// panto view: strip charts of the live panto topics, fed by ws://<this host>/live (JSON, one
// object per server tick: {"series": {name: [t_s, value]}, "text": {name: {t, value, level}}}).
// Read-only: the page never sends anything to the server.
"use strict";
(function () {
  const WINDOW_S = 10;                      // sim-time span shown by every chart [s]
  const CHARTS = [                          // chart title, unit, series names, display scale
    {title: "contact force F_c", unit: "N", series: ["F_c"], scale: 1},
    {title: "damper force F_d (measured, model)", unit: "N", series: ["F_d", "F_d_model"], scale: 1},
    {title: "damper stroke x", unit: "mm", series: ["x"], scale: 1000},
    {title: "realtime loop timing", unit: "ms", series: ["period_p99", "rtt_p99", "bench_delay"], scale: 1000},
  ];
  const COLORS = ["#0969da", "#cf222e", "#1a7f37"];
  const state = {points: {}, texts: {}, updates: 0, drawn: {}, meta: null, connected: false};
  window.pantoView = state;                 // for tests and the console
  const rows = {};
  const charts = [];

  function readout(name, label) {
    if (rows[name]) return rows[name];
    const tr = document.createElement("tr");
    tr.innerHTML = "<td></td><td class='value'></td><td class='t'></td>";
    tr.children[0].textContent = label;
    tr.children[1].id = "value-" + name;
    tr.children[2].id = "t-" + name;
    document.querySelector("#readouts tbody").appendChild(tr);
    rows[name] = tr;
    return tr;
  }

  function makeCharts() {
    const box = document.getElementById("charts");
    for (const spec of CHARTS) {
      const div = document.createElement("div");
      div.className = "chart";
      div.id = "chart-" + spec.series[0];
      box.appendChild(div);
      const series = [{label: "t [s]"}].concat(spec.series.map((name, i) => ({
        label: (state.meta.series[name] || [name])[0], stroke: COLORS[i], width: 1.5,
        spanGaps: true, show: true,
      })));
      const u = new uPlot({
        title: spec.title + " [" + spec.unit + "]", width: 560, height: 220,
        scales: {x: {time: false}}, series: series,
        axes: [{label: "sim time [s]"}, {label: spec.unit, size: 60}],
      }, [[]].concat(spec.series.map(() => [])), div);
      charts.push({spec: spec, u: u});
    }
  }

  function format(value, unit) {
    if (unit === "s") return (value * 1000).toFixed(3) + " ms";
    if (unit === "m") return (value * 1000).toFixed(3) + " mm";
    return value.toFixed(3) + " " + unit;
  }

  function apply(update) {
    for (const [name, point] of Object.entries(update.series || {})) {
      const list = state.points[name] || (state.points[name] = []);
      list.push(point);
      while (list.length && list[0][0] < point[0] - WINDOW_S) list.shift();
      const [label, unit] = state.meta.series[name] || [name, ""];
      const tr = readout(name, label);
      tr.hidden = false;
      tr.children[1].textContent = format(point[1], unit);
      tr.children[1].dataset.value = String(point[1]);
      tr.children[2].textContent = point[0].toFixed(3);
      tr.children[2].dataset.t = String(point[0]);
    }
    for (const [name, item] of Object.entries(update.text || {})) {
      state.texts[name] = item;
      const tr = readout(name, state.meta.texts[name] || name);
      tr.hidden = false;
      tr.children[1].textContent = item.value || "(none)";
      tr.children[1].dataset.value = item.value;
      tr.children[1].className = "value level-" + item.level;
      tr.children[2].textContent = item.t === null ? "" : item.t.toFixed(3);
      tr.children[2].dataset.t = String(item.t);
    }
    state.updates += 1;
    scheduleDraw();
  }

  let pending = false;
  function scheduleDraw() {
    if (pending) return;
    pending = true;
    requestAnimationFrame(draw);
  }
  function draw() {
    pending = false;
    for (const {spec, u} of charts) {
      // one x array per chart: the union of its series' stamps; a series without a sample at
      // a stamp gets null (a gap that spanGaps bridges)
      const xs = new Set();
      for (const name of spec.series) for (const p of state.points[name] || []) xs.add(p[0]);
      const x = Array.from(xs).sort((a, b) => a - b);
      const index = new Map(x.map((t, i) => [t, i]));
      const data = [x];
      for (const name of spec.series) {
        const y = new Array(x.length).fill(null);
        for (const p of state.points[name] || []) y[index.get(p[0])] = p[1] * spec.scale;
        data.push(y);
      }
      u.setData(data);
      state.drawn[spec.series[0]] = x.length;
    }
    document.body.dataset.drawn = String(state.updates);
  }

  function connect() {
    const link = document.getElementById("link");
    const ws = new WebSocket((location.protocol === "https:" ? "wss://" : "ws://") + location.host + "/live");
    ws.onmessage = (event) => {
      const msg = JSON.parse(event.data);
      if (msg.hello) {
        if (!state.meta) {
          state.meta = msg.hello;
          // read-out rows in a fixed order, hidden until their first value
          for (const [name, meta] of Object.entries(msg.hello.series)) readout(name, meta[0]).hidden = true;
          for (const [name, label] of Object.entries(msg.hello.texts)) readout(name, label).hidden = true;
          makeCharts();
        }
        state.connected = true;
        link.textContent = "live, " + msg.hello.rate_hz + " Hz";
        link.className = "level-0";
        return;
      }
      apply(msg);
    };
    ws.onclose = () => {
      state.connected = false;
      link.textContent = "disconnected; retrying";
      link.className = "level-2";
      setTimeout(connect, 1000);
    };
  }
  connect();
})();
