(function () {
  var status = document.getElementById('viewer-status');
  try {
    var F = (window.DS_FRAMES || []).filter(function (f) { return !!f; });
    if (!F.length) throw new Error('no frame script loaded');
    var view = dsViewer(F[0]);
    var geometries = F.map(function () { return null; });
    var slider = document.getElementById('frame'), label =
        document.getElementById('frame-label'), button =
        document.getElementById('play');
    slider.max = F.length - 1;
    function show(i) {
      if (!geometries[i]) geometries[i] = dsGeometry(F[i]);
      view.setGeometry(geometries[i]);
      slider.value = i;
      label.textContent = F[i].name + ' (' + (i + 1) + '/' + F.length + ')';
    }
    status.setAttribute('data-frames', F.length);
    show(F.length - 1);
    status.setAttribute('data-drawn-last', view.drawnPixels());
    show(0);
    status.setAttribute('data-drawn-pixels', view.drawnPixels());
    var timer = null;
    function stop() { clearInterval(timer); timer = null; button.textContent = 'Play'; }
    button.onclick = function () {
      if (timer) return stop();
      button.textContent = 'Pause';
      timer = setInterval(function () {
        show((Number(slider.value) + 1) % F.length);
      }, 1000 / window.DS_FPS);
    };
    slider.oninput = function () { stop(); show(Number(slider.value)); };
    status.textContent = F.length + ' frames, up to ' +
        Math.max.apply(null, F.map(function (f) { return f.faces; })) +
        ' faces each (simplified for the browser); drag to rotate.';
  } catch (e) {
    status.textContent = '3D view failed: ' + e;
    console.error('3D view failed: ' + e);
  }
})();
