(function () {
  var status = document.getElementById('viewer-status');
  try {
    var M = window.DS_MESH;
    if (!M) throw new Error('report/mesh.js did not load');
    var view = dsViewer(M);
    status.setAttribute('data-drawn-pixels', view.drawnPixels());
    status.setAttribute('data-coloured-pixels', view.colouredPixels());
    status.textContent = M.faces + (M.texture ?
        ' faces, textured (mesh_textured.obj); ' :
        ' faces (simplified for the browser); ') +
        'drag to rotate, scroll to zoom, right-drag to pan.';
  } catch (e) {
    status.textContent = '3D view failed: ' + e;
    console.error('3D view failed: ' + e);
  }
})();
