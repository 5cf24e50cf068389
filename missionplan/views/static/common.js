/* What the mission map and the batch map share: the optional base tiles, and HTML escaping. */
window.mpCommon = {
  /* base tiles, only when the page was given a tile URL; each tile that fails is counted on <html> */
  tiles: function (map, data, root) {
    if (!data.tiles) return;
    var tiles = L.tileLayer(data.tiles.url, { maxZoom: 22, maxNativeZoom: 19, attribution: data.tiles.attribution });
    var tileErrors = 0;
    tiles.on("tileerror", function () {
      tileErrors += 1;
      root.setAttribute("data-mp-tile-errors", String(tileErrors));
      document.getElementById("mp-tile-note").hidden = false;
    });
    tiles.addTo(map);
  },
  /* the buildings: one tooltip for the whole group, its text made when it opens (55k tooltips would not
     be light); each entry is [index, height, bottom, colour, height source, name, rings] */
  buildings: function (list, renderer, fillOpacity) {
    var esc = window.mpCommon.esc;
    var group = L.featureGroup();
    list.forEach(function (b) {
      var poly = L.polygon(b[6], {
        renderer: renderer, className: "mp-building", color: "#33334d", weight: 0.6, opacity: 0.6,
        fillColor: b[3], fillOpacity: fillOpacity,
      });
      poly.mp = b;
      group.addLayer(poly);
    });
    group.bindTooltip(function (layer) {
      var b = layer.mp;
      var name = b[5] ? " (" + esc(b[5]) + ")" : "";
      var span = b[2] > 0 ? b[1] + " m tall, from " + b[2] + " m up" : b[1] + " m tall";
      return "<b>building #" + b[0] + name + "</b><br>" + span + "<br>height from: " + esc(b[4]) +
        "<br>feature index " + b[0];
    }, { sticky: true, className: "mp-tip" });
    return group;
  },
  esc: function (text) {
    return String(text).replace(/[&<>"]/g, function (c) {
      return { "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;" }[c];
    });
  }
};
