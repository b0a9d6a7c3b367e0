// Click a column header of a sortable table to sort its rows by that column; numbers (the first
// number in a cell) sort as numbers, other cells as text. A second click reverses the order.
document.querySelectorAll("table.sortable").forEach(function (table) {
  var heads = table.tHead ? table.tHead.rows[0].cells : [];
  Array.prototype.forEach.call(heads, function (th, col) {
    th.tabIndex = 0;
    function sort() {
      var up = th.getAttribute("aria-sort") !== "ascending";
      Array.prototype.forEach.call(heads, function (h) { h.removeAttribute("aria-sort"); });
      th.setAttribute("aria-sort", up ? "ascending" : "descending");
      var body = table.tBodies[0];
      var rows = Array.prototype.slice.call(body.rows);
      function key(row) {
        var text = row.cells[col] ? row.cells[col].textContent.trim() : "";
        var m = text.match(/^-?\d+(\.\d+)?(e[-+]?\d+)?/i);
        return m ? [0, parseFloat(m[0]), text] : [1, 0, text];
      }
      rows.sort(function (a, b) {
        var x = key(a), y = key(b), d = x[0] - y[0] || x[1] - y[1] || x[2].localeCompare(y[2]);
        return up ? d : -d;
      });
      rows.forEach(function (r) { body.appendChild(r); });
    }
    th.addEventListener("click", sort);
    th.addEventListener("keydown", function (e) { if (e.key === "Enter") { sort(); } });
  });
});
