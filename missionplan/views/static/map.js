/* missionplan's mission map: draws the page's JSON (#mp-data) with Leaflet. No network unless tiles are given. */
(function () {
  "use strict";
  var t0 = performance.now();
  var data = JSON.parse(document.getElementById("mp-data").textContent);
  var root = document.documentElement;
  var C = data.colours; /* the same as the legend's and the sheet's (panel.py) */

  var map = L.map("mp-map", { zoomSnap: 0.25, maxZoom: 22, preferCanvas: false });
  /* one SVG renderer for all vectors: its paths carry our classes, which the tests and the legend rely on */
  var renderer = L.svg({ padding: 0.5 });
  var overlays = {};
  /* the view first: a renderer added before the map has a view would clip against no bounds */
  var extent = L.latLngBounds(data.out.concat(data.back || [], [data.home.slice(0, 2), data.goal.slice(0, 2)]));
  map.fitBounds(extent.pad(0.08));

  window.mpCommon.tiles(map, data, root);
  var esc = window.mpCommon.esc;

  var buildings = window.mpCommon.buildings(data.buildings, renderer, 0.75);
  buildings.addTo(map);
  overlays["Buildings (colour: height)"] = buildings;

  if (data.rejected.length) {
    var rejected = L.featureGroup();
    data.rejected.forEach(function (r) {
      var tip = "<b>rejected feature " + r[0] + "</b><br>" + esc(r[1]) + "<br>not an obstacle to the planner";
      var style = { renderer: renderer, className: "mp-rejected", color: C.rejected, weight: 2, dashArray: "4 3", fill: false };
      var layer = null;
      if (r[2] === "Polygon" || r[2] === "MultiPolygon") layer = L.polygon(r[3], style);
      else if (r[2] === "LineString" || r[2] === "MultiLineString") layer = L.polyline(r[3], style);
      else if (r[2] === "Point") layer = L.circleMarker(r[3], Object.assign({ radius: 5 }, style));
      if (layer) rejected.addLayer(layer.bindTooltip(tip, { sticky: true, className: "mp-tip" }));
    });
    rejected.addTo(map);
    overlays["Rejected features"] = rejected;
  }

  /* UAS zones: above the buildings, so that a zone over a building still answers a hover; a zone that does not
     apply at the flight's time is dashed and pale, one the route crosses outlined heavier and marked */
  if (data.zones && data.zones.length) {
    var zones = L.featureGroup();
    data.zones.forEach(function (z) {
      var limits = z.volumes.map(function (v) { return esc(v.lower) + " – " + esc(v.upper); });
      var tip = "<b>zone " + esc(z.id) + (z.name ? " (" + esc(z.name) + ")" : "") + "</b><br>" + esc(z.restriction) +
        " (" + esc(z.restrictionText) + ")<br>status: " + esc(z.status) + (z.distance !== "-" ? ", " + esc(z.distance) +
        " from the route" : "") + "<br>limits: " + limits.join("; ") + "<br>applies: " + esc(z.when) +
        (z.message ? "<br>" + esc(z.message) : "");
      var style = {
        renderer: renderer, className: z.className, color: z.colour, weight: z.crossed ? 3.5 : 1.8,
        opacity: z.applies ? 0.95 : 0.6, fillColor: z.colour, fillOpacity: z.applies ? 0.22 : 0.06,
        dashArray: z.applies ? null : "5 5",
      };
      z.volumes.forEach(function (v) {
        var layer = v.latlngs.length >= 3 ? L.polygon(v.latlngs, style) : v.circle ?
          L.circle([v.circle[0], v.circle[1]], Object.assign({ radius: v.circle[2] }, style)) : null;
        if (!layer) return;
        zones.addLayer(layer.bindTooltip(tip, { sticky: true, className: "mp-tip" }));
        if (z.crossed) {
          zones.addLayer(L.marker(layer.getBounds().getCenter(), {
            icon: L.divIcon({ className: "mp-zone-mark", html: "!", iconSize: [18, 18], iconAnchor: [9, 9] }),
            title: "the route crosses zone " + z.id, keyboard: false,
          }).bindTooltip(tip, { className: "mp-tip" }));
        }
      });
    });
    zones.addTo(map);
    overlays["UAS zones"] = zones;
  }

  if (data.volumes) {
    var volumes = L.featureGroup();
    data.volumes.forEach(function (v) {
      volumes.addLayer(L.polygon(v.latlngs, {
        renderer: renderer, className: "mp-volume", color: C.volume, weight: 1.5, fillOpacity: 0.08,
      }).bindTooltip(esc(v.label), { sticky: true, className: "mp-tip" }));
    });
    volumes.addTo(map);
    overlays["Operational volumes"] = volumes;
  }

  if (data.fence) {
    var fence = L.polygon(data.fence.polygon, {
      renderer: renderer, className: "mp-fence", color: C.fence, weight: 2, dashArray: "8 5", fill: false,
    }).bindTooltip(esc(data.fence.label), { sticky: true, className: "mp-tip" });
    fence.addTo(map);
    overlays["Geofence"] = fence;
  }

  if (data.zoneFence) {
    var zoneFence = L.featureGroup();
    data.zoneFence.forEach(function (x) {
      var style = {
        renderer: renderer, className: "mp-zone-fence", color: C.zoneFence, weight: 2, dashArray: "3 4", fill: false,
      };
      var layer = x.circle ? L.circle([x.circle[0], x.circle[1]], Object.assign({ radius: x.circle[2] }, style)) :
        L.polygon(x.polygon, style);
      zoneFence.addLayer(layer.bindTooltip(esc(x.label), { sticky: true, className: "mp-tip" }));
    });
    zoneFence.addTo(map);
    overlays["Zone fence exclusions"] = zoneFence;
  }

  var route = L.featureGroup();
  route.addLayer(L.polyline(data.out, { renderer: renderer, className: "mp-route", color: C.route, weight: 4 }));
  if (data.back) {
    route.addLayer(L.polyline(data.back, {
      renderer: renderer, className: "mp-route-back", color: C.back, weight: 3, dashArray: "7 6",
    }));
  }
  route.addTo(map);
  overlays["Route" + (data.back ? " and the way back" : "")] = route;

  var wps = L.featureGroup();
  var labelled = data.waypoints.length <= 60;
  data.waypoints.forEach(function (w) {
    var seq = w[4] === null ? "" : " · mission seq " + w[4];
    var m = L.circleMarker([w[0], w[1]], {
      renderer: renderer, className: "mp-waypoint", radius: 5, color: "#7a0c0e", weight: 2,
      fillColor: "#ffffff", fillOpacity: 1,
    });
    /* w[5]: this place's label ("0, 12" where a round trip comes home), null where an earlier waypoint has it */
    m.bindTooltip("<b>" + (w[5] === null ? w[3] : w[5]) + "</b> " + w[2] + " m", {
      permanent: labelled && w[5] !== null, direction: "right", offset: [6, 0], className: "mp-wp-label",
    });
    m.bindPopup("waypoint " + w[3] + seq + "<br>" + w[2] + " m above home<br>" + w[0] + ", " + w[1]);
    wps.addLayer(m);
  });
  wps.addTo(map);
  overlays["Waypoints"] = wps;

  function pin(latlng, letter, cls, text) {
    return L.marker(latlng, {
      icon: L.divIcon({ className: "mp-pin " + cls, html: letter, iconSize: [22, 22], iconAnchor: [11, 11] }),
      title: text, keyboard: false, zIndexOffset: 1000,
    }).bindTooltip(esc(text), { direction: "top", offset: [0, -10], className: "mp-tip" });
  }
  var ends = L.featureGroup([
    pin(data.home, "H", "mp-home", "home (start): " + data.home[2] + " m above home's ground"),
    pin(data.goal, "G", "mp-goal", "goal: " + data.goal[2] + " m above home"),
  ]).addTo(map);
  overlays["Home and goal"] = ends;

  if (data.closest) {
    var c = data.closest;
    var closest = L.featureGroup([
      L.polyline([c.route, c.building], { renderer: renderer, className: "mp-closest", color: C.closest, weight: 3 }),
      L.circleMarker(c.route, {
        renderer: renderer, className: "mp-closest-point", radius: 6, color: C.closest, weight: 3, fill: false,
      }).bindTooltip("smallest clearance: " + esc(c.label), { permanent: true, direction: "left", className: "mp-closest-label" }),
    ]).addTo(map);
    overlays["Smallest clearance"] = closest;
  }

  if (data.rtl) {
    var r = data.rtl;
    var rtl = L.featureGroup([
      L.polyline([r.from, r.home], {
        renderer: renderer, className: "mp-rtl", color: C.rtl, weight: 2.5, dashArray: "2 6", lineCap: "round",
      }),
      L.circleMarker(r.from, {
        renderer: renderer, className: "mp-rtl-point", radius: 7, color: C.rtl, weight: 3, fillColor: "#ffd400",
        fillOpacity: 1,
      }).bindTooltip(esc(r.label), { direction: "bottom", className: "mp-tip" }),
    ]);
    if (r.building) {
      rtl.addLayer(L.polygon(r.building, {
        renderer: renderer, className: "mp-rtl-building", color: C.rtl, weight: 3, fill: false,
      }));
    }
    rtl.addTo(map);
    overlays["Failsafe RTL (unsafe)"] = rtl;
  }

  L.control.scale({ imperial: false, maxWidth: 160 }).addTo(map);
  L.control.layers(null, overlays, { collapsed: true }).addTo(map);
  map.attributionControl.addAttribution("missionplan");

  root.setAttribute("data-mp-buildings", String(data.buildings.length));
  root.setAttribute("data-mp-render-ms", (performance.now() - t0).toFixed(1)); /* this script's own time */
  root.setAttribute("data-mp-ready-ms", performance.now().toFixed(1)); /* since the page's navigation began */
  /* a task after the next frame runs once the map has been laid out and painted */
  requestAnimationFrame(function () {
    setTimeout(function () { root.setAttribute("data-mp-painted-ms", performance.now().toFixed(1)); }, 0);
  });
  root.setAttribute("data-mp-ready", "1");
})();
