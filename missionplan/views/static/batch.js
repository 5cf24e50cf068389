/* missionplan's batch map: draws the page's JSON (#mp-data) with Leaflet and moves the vehicles with the slider.
   The positions are precomputed (one a second from each departure); this only interpolates. No network. */
(function () {
  "use strict";
  var data = JSON.parse(document.getElementById("mp-data").textContent);
  var root = document.documentElement;

  var map = L.map("mp-map", { zoomSnap: 0.25, maxZoom: 22 });
  var renderer = L.svg({ padding: 0.5 }); /* SVG paths carry our classes, which the tests read */
  var overlays = {};
  var extent = L.latLngBounds([]);
  data.missions.forEach(function (m) { extent.extend(m.route); });
  map.fitBounds(extent.pad(0.08)); /* the view first: a renderer added before it would clip against nothing */

  window.mpCommon.tiles(map, data, root);
  var esc = window.mpCommon.esc;
  function utc(ms) { return new Date(ms).toISOString().replace("T", " ").replace(/\.\d+Z$/, " UTC"); }

  var buildings = window.mpCommon.buildings(data.buildings, renderer, 0.6);
  buildings.addTo(map);
  overlays["Buildings (colour: height)"] = buildings;

  /* intent volumes: faint outlines; the ones whose window holds the slider's time stand out (update()) */
  var volumes = L.featureGroup();
  var volumeLayers = [];
  data.missions.forEach(function (m) {
    m.volumes.forEach(function (v, k) {
      var layer = L.polygon(v.latlngs, {
        renderer: renderer, className: "mp-intent", color: m.colour, weight: 1, opacity: 0.35, fillOpacity: 0.03,
        interactive: true,
      }).bindTooltip("<b>" + esc(m.id) + "</b> volume " + k + "<br>" + utc(v.from) + " to " + utc(v.until) +
        "<br>" + v.lower + " to " + v.upper + " m above the WGS 84 ellipsoid", { sticky: true, className: "mp-tip" });
      layer.mp = { volume: v, mission: m, active: null };
      volumeLayers.push(layer);
      volumes.addLayer(layer);
    });
  });
  volumes.addTo(map);
  overlays["Intent volumes"] = volumes;

  var routes = L.featureGroup();
  data.missions.forEach(function (m) {
    routes.addLayer(L.polyline(m.route, {
      renderer: renderer, className: "mp-batch-route", color: m.colour, weight: 3.5, opacity: 0.9,
    }).bindTooltip("<b>" + esc(m.id) + "</b> departs " + esc(m.departText), { sticky: true, className: "mp-tip" }));
    /* the id at the goal: the vehicle's own label stands at the start until it leaves */
    routes.addLayer(L.circleMarker(m.route[m.route.length - 1], {
      renderer: renderer, className: "mp-batch-goal", radius: 4, color: m.colour, weight: 2, fillColor: "#fff",
      fillOpacity: 1,
    }).bindTooltip(esc(m.id), { permanent: true, direction: "right", offset: [5, 0], className: "mp-route-label" }));
  });
  routes.addTo(map);
  overlays["Routes"] = routes;

  var conflicts = L.featureGroup();
  var conflictMarks = data.conflicts.map(function (c) {
    var mark = L.marker([c.lat, c.lon], {
      icon: L.divIcon({ className: "mp-conflict", html: "!", iconSize: [20, 20], iconAnchor: [10, 10] }),
      title: c.a + " × " + c.b, keyboard: false, zIndexOffset: 500,
    }).bindTooltip("<b>" + esc(c.a) + " × " + esc(c.b) + "</b> as asked<br>" + esc(c.fromText) + " to " +
      esc(c.untilText), { className: "mp-tip" });
    mark.mp = c;
    conflicts.addLayer(mark);
    return mark;
  });
  if (data.conflicts.length) {
    conflicts.addTo(map);
    overlays["Conflicts as asked"] = conflicts;
  }

  /* the vehicles: one marker each, moved by update() */
  var vehicles = {};
  var fleet = L.featureGroup();
  data.missions.forEach(function (m) {
    var marker = L.circleMarker([m.track.lat[0], m.track.lon[0]], {
      renderer: renderer, className: "mp-vehicle", radius: 7, color: "#fff", weight: 2, fillColor: m.colour,
      fillOpacity: 1,
    }).bindTooltip(esc(m.id), { permanent: true, direction: "right", offset: [8, 0], className: "mp-vehicle-label" });
    vehicles[m.id] = marker;
    fleet.addLayer(marker);
  });
  fleet.addTo(map);
  overlays["Vehicles"] = fleet;

  /* where a mission is at ms: its samples interpolated; before departure at home, after landing at the goal */
  function where(m, ms) {
    var t = m.track.t, s = (ms - m.depart) / 1000;
    var n = t.length - 1;
    if (s <= 0) return { lat: m.track.lat[0], lon: m.track.lon[0], alt: m.track.alt[0], state: "waiting" };
    if (s >= t[n]) return { lat: m.track.lat[n], lon: m.track.lon[n], alt: m.track.alt[n], state: "landed" };
    var i = Math.min(Math.floor(s / data.step), n - 1); /* samples are step apart, but for the last one */
    while (i > 0 && t[i] > s) i -= 1;
    while (i < n - 1 && t[i + 1] <= s) i += 1;
    var f = (s - t[i]) / (t[i + 1] - t[i]);
    function at(a) { return a[i] + f * (a[i + 1] - a[i]); }
    return { lat: at(m.track.lat), lon: at(m.track.lon), alt: at(m.track.alt), state: "flying" };
  }

  var slider = document.getElementById("mp-time");
  var clock = document.getElementById("mp-clock");
  var span = Math.max(1, Math.ceil((data.end - data.start) / 1000));
  slider.max = String(span);
  var now = data.start;

  function update(ms) {
    now = Math.min(Math.max(ms, data.start), data.start + span * 1000);
    clock.textContent = utc(now);
    var active = 0;
    data.missions.forEach(function (m) {
      var p = where(m, now);
      var marker = vehicles[m.id];
      marker.setLatLng([p.lat, p.lon]);
      marker.setStyle({ fillOpacity: p.state === "flying" ? 1 : 0.35 });
      marker.setTooltipContent(esc(m.id) + (p.state === "flying" ? " " + p.alt.toFixed(0) + " m" : " (" + p.state + ")"));
    });
    volumeLayers.forEach(function (layer) {
      var v = layer.mp.volume, on = v.from <= now && now <= v.until;
      if (on) active += 1;
      if (on === layer.mp.active) return; /* restyle only what changed: a batch has thousands of volumes */
      layer.mp.active = on;
      layer.setStyle(on ? { weight: 2, opacity: 0.95, fillOpacity: 0.2 } : { weight: 1, opacity: 0.35, fillOpacity: 0.03 });
      var el = layer.getElement();
      if (el) L.DomUtil[on ? "addClass" : "removeClass"](el, "mp-intent-active");
    });
    conflictMarks.forEach(function (mark) {
      var el = mark.getElement(), c = mark.mp;
      if (el) L.DomUtil[c.from <= now && now <= c.until ? "addClass" : "removeClass"](el, "mp-conflict-now");
    });
    root.setAttribute("data-mp-time", new Date(now).toISOString());
    root.setAttribute("data-mp-active-volumes", String(active));
  }

  slider.addEventListener("input", function () { update(data.start + Number(slider.value) * 1000); });

  var play = document.getElementById("mp-play");
  var speed = document.getElementById("mp-speed");
  var playing = false, last = null;
  function frame(stamp) {
    if (!playing) return;
    if (last !== null) {
      update(now + (stamp - last) * Number(speed.value));
      slider.value = String(Math.round((now - data.start) / 1000));
      if (now >= data.start + span * 1000) setPlaying(false);
    }
    last = stamp;
    if (playing) requestAnimationFrame(frame);
  }
  function setPlaying(on) {
    playing = on;
    last = null;
    play.textContent = on ? "pause" : "play";
    play.setAttribute("aria-label", on ? "pause" : "play");
    if (on) {
      if (now >= data.start + span * 1000) update(data.start); /* at the end: play again from the start */
      requestAnimationFrame(frame);
    }
  }
  play.addEventListener("click", function () { setPlaying(!playing); });

  L.control.scale({ imperial: false, maxWidth: 160 }).addTo(map);
  L.control.layers(null, overlays, { collapsed: true }).addTo(map);
  map.attributionControl.addAttribution("missionplan");

  /* the page's state, for a reader (and the browser test): set a time, read where each vehicle is */
  window.mpBatch = {
    data: data,
    vehicles: vehicles,
    setTime: function (ms) { slider.value = String(Math.round((ms - data.start) / 1000)); update(ms); },
    time: function () { return now; },
    where: where,
  };
  update(data.start);
  root.setAttribute("data-mp-buildings", String(data.buildings.length));
  root.setAttribute("data-mp-ready", "1");
})();
