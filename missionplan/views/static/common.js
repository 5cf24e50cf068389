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
  esc: function (text) {
    return String(text).replace(/[&<>"]/g, function (c) {
      return { "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;" }[c];
    });
  }
};
