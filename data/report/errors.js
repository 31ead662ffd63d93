// Errors on this page (scripts that fail to load, exceptions, console
// errors) are counted on <html data-errors>, which the browser test reads.
window.dsErrors = [];
function dsNote(message) {
  window.dsErrors.push(String(message));
  document.documentElement.setAttribute('data-errors', window.dsErrors.length);
}
window.addEventListener('error', function (e) {
  dsNote(e.message || (e.target && (e.target.src || e.target.href)) || 'error');
}, true);
(function () {
  var original = console.error;
  console.error = function () {
    dsNote(Array.prototype.join.call(arguments, ' '));
    original.apply(console, arguments);
  };
})();
