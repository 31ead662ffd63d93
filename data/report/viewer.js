function dsDecode(b64, Type) {
  var s = atob(b64), u = new Uint8Array(s.length);
  for (var i = 0; i < s.length; ++i) u[i] = s.charCodeAt(i);
  return new Type(u.buffer);
}
function dsGeometry(M) {
  var geometry = new THREE.BufferGeometry();
  geometry.setAttribute('position',
      new THREE.BufferAttribute(dsDecode(M.positions, Float32Array), 3));
  if (M.colors)
    geometry.setAttribute('color',
        new THREE.BufferAttribute(dsDecode(M.colors, Uint8Array), 3, true));
  if (M.uvs)
    geometry.setAttribute('uv',
        new THREE.BufferAttribute(dsDecode(M.uvs, Float32Array), 2));
  geometry.setIndex(new THREE.BufferAttribute(dsDecode(M.indices, Uint32Array), 1));
  geometry.computeVertexNormals();
  return geometry;
}
// The atlas of a textured mesh as a DataTexture: no image to load, so the
// first frame is already textured.
function dsTexture(T) {
  var texture = new THREE.DataTexture(dsDecode(T.rgba, Uint8Array), T.width,
                                      T.height, THREE.RGBAFormat);
  texture.magFilter = THREE.LinearFilter;
  texture.minFilter = THREE.LinearFilter;
  texture.needsUpdate = true;
  return texture;
}
function dsViewer(M) {
  var material = new THREE.MeshStandardMaterial({
    color: M.colors || M.texture ? 0xffffff : 0xbbbbbb,
    vertexColors: !!M.colors, map: M.texture ? dsTexture(M.texture) : null,
    roughness: 0.85, metalness: 0.0});
  var el = document.getElementById('viewer');
  var renderer = new THREE.WebGLRenderer({antialias: true});
  renderer.setPixelRatio(window.devicePixelRatio || 1);
  renderer.setSize(el.clientWidth, el.clientHeight);
  el.appendChild(renderer.domElement);
  var scene = new THREE.Scene();
  scene.background = new THREE.Color(0xf4f4f4);
  var mesh = new THREE.Mesh(dsGeometry(M), material);
  scene.add(mesh);
  scene.add(new THREE.HemisphereLight(0xffffff, 0x555555, 0.8));
  var camera = new THREE.PerspectiveCamera(
      35, el.clientWidth / el.clientHeight, 0.01, 100);
  var light = new THREE.DirectionalLight(0xffffff, 0.7);
  light.position.set(0.3, 1, 1);
  camera.add(light);
  scene.add(camera);
  camera.up.set(M.up[0], M.up[1], M.up[2]);
  // Far enough that the mesh's whole bounding sphere is in view, in the
  // narrower of the two fields of view (a blob from a wide rig too).
  var half = Math.PI / 360 * camera.fov;
  var narrow = Math.min(half, Math.atan(Math.tan(half) * camera.aspect));
  var d = 1.05 * M.radius / Math.sin(narrow);
  camera.far = d + 4 * M.radius;
  camera.updateProjectionMatrix();
  camera.position.set(M.front[0] * d, M.front[1] * d, M.front[2] * d);
  camera.lookAt(0, 0, 0);
  var controls = new THREE.OrbitControls(camera, renderer.domElement);
  function draw() { renderer.render(scene, camera); }
  controls.addEventListener('change', draw);
  window.addEventListener('resize', function () {
    renderer.setSize(el.clientWidth, el.clientHeight);
    camera.aspect = el.clientWidth / el.clientHeight;
    camera.updateProjectionMatrix();
    draw();
  });
  // Pixels that differ from the background: proof that the mesh drew.
  function drawnPixels() {
    draw();
    var gl = renderer.getContext();
    var w = gl.drawingBufferWidth, h = gl.drawingBufferHeight;
    var px = new Uint8Array(w * h * 4);
    gl.readPixels(0, 0, w, h, gl.RGBA, gl.UNSIGNED_BYTE, px);
    var drawn = 0;
    for (var i = 0; i < px.length; i += 4)
      if (Math.abs(px[i] - 244) + Math.abs(px[i + 1] - 244) +
          Math.abs(px[i + 2] - 244) > 24) ++drawn;
    return drawn;
  }
  // Pixels of a clear hue (channels 40 levels apart): the grey shading of
  // an uncoloured mesh has none, a texture's or vertex colours' do.
  function colouredPixels() {
    draw();
    var gl = renderer.getContext();
    var w = gl.drawingBufferWidth, h = gl.drawingBufferHeight;
    var px = new Uint8Array(w * h * 4);
    gl.readPixels(0, 0, w, h, gl.RGBA, gl.UNSIGNED_BYTE, px);
    var coloured = 0;
    for (var i = 0; i < px.length; i += 4)
      if (Math.max(px[i], px[i + 1], px[i + 2]) -
          Math.min(px[i], px[i + 1], px[i + 2]) > 40) ++coloured;
    return coloured;
  }
  function setGeometry(geometry) {
    mesh.geometry.dispose();
    mesh.geometry = geometry;
    draw();
  }
  draw();
  return {draw: draw, setGeometry: setGeometry, drawnPixels: drawnPixels,
          colouredPixels: colouredPixels};
}
