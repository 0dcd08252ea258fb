// The 3-D motion view of report.html (pipeline/report/view3d.py writes its data).
// Poses are precomputed per frame in Python; this only builds the scene and sets transforms.
// Needs window.View3D.THREE and window.View3D.OrbitControls (three.js r160, inlined before this).
(function () {
  "use strict";
  var V = window.View3D;
  if (V.mount) return;  // a second view on the page reuses the first definition
  var THREE = V.THREE;
  V.views = {};

  function bytes(b64) {
    var s = atob(b64), a = new Uint8Array(s.length);
    for (var i = 0; i < s.length; i++) a[i] = s.charCodeAt(i);
    return a.buffer;
  }
  function f32(b64) { return new Float32Array(bytes(b64)); }

  function geometry(shape) {
    var g;
    if (shape.kind === "mesh") {
      g = new THREE.BufferGeometry();
      g.setAttribute("position", new THREE.BufferAttribute(f32(shape.vertices), 3));
      var idx = shape.index_type === "uint16" ? new Uint16Array(bytes(shape.faces)) : new Uint32Array(bytes(shape.faces));
      g.setIndex(new THREE.BufferAttribute(idx, 1));
    } else if (shape.kind === "box") {
      g = new THREE.BoxGeometry(shape.size[0], shape.size[1], shape.size[2]);
    } else if (shape.kind === "sphere") {
      g = new THREE.SphereGeometry(shape.radius, 24, 16);
    } else {  // cylinder (and capsule) along the local z axis, centred
      g = new THREE.CylinderGeometry(shape.radius, shape.radius, shape.length, 24);
      g.rotateX(Math.PI / 2);
    }
    g.computeVertexNormals();
    return g;
  }

  function webglAvailable() {
    try {
      var c = document.createElement("canvas");
      var gl = window.WebGLRenderingContext && (c.getContext("webgl2") || c.getContext("webgl"));
      var lose = gl && gl.getExtension("WEBGL_lose_context");
      if (lose) lose.loseContext();  // a probe only: free the context for the renderer's own
      return !!gl;
    } catch (e) { return false; }
  }

  // One copy of the arm per motion: a group per body, the shapes inside at their local poses.
  function buildCopy(scene, data, geoms, m, order) {
    var mat = new THREE.MeshStandardMaterial({color: m.color, flatShading: true, metalness: 0.15, roughness: 0.65,
                                              transparent: m.opacity < 1, opacity: m.opacity, depthWrite: m.opacity >= 1});
    var bodies = [];
    for (var b = 0; b < data.bodies; b++) { bodies.push(new THREE.Group()); scene.add(bodies[b]); }
    data.shapes.forEach(function (s, k) {
      var mesh = new THREE.Mesh(geoms[k], mat);
      mesh.position.fromArray(s.pos);
      mesh.quaternion.fromArray(s.quat);
      mesh.renderOrder = order;
      bodies[s.body].add(mesh);
    });
    var path = new THREE.BufferGeometry();
    path.setAttribute("position", new THREE.BufferAttribute(f32(m.ee), 3));
    var line = new THREE.Line(path, new THREE.LineBasicMaterial({color: m.color, transparent: true, opacity: 0.9}));
    scene.add(line);
    return {bodies: bodies, pos: f32(m.pos), quat: f32(m.quat)};
  }

  function setPoses(copy, k) {
    var B = copy.bodies.length;
    for (var b = 0; b < B; b++) {
      var i = k * B + b;
      copy.bodies[b].position.set(copy.pos[3 * i], copy.pos[3 * i + 1], copy.pos[3 * i + 2]);
      copy.bodies[b].quaternion.set(copy.quat[4 * i], copy.quat[4 * i + 1], copy.quat[4 * i + 2], copy.quat[4 * i + 3]);
    }
  }

  // Camera distance from the bounding sphere of the first motion (the plan) at five frames: a
  // ghost that drifts far away does not shrink the arm to a dot.
  function fitCamera(camera, controls, copies, data, scene) {
    var box = new THREE.Box3(), c = copies[0];
    [0, 0.25, 0.5, 0.75, 1].forEach(function (s) {
      setPoses(c, Math.round(s * (data.frames - 1)));
      c.bodies.forEach(function (o) { o.updateMatrixWorld(true); box.expandByObject(o); });
    });
    var sphere = box.getBoundingSphere(new THREE.Sphere());
    var r = Math.max(sphere.radius, 1e-3);
    var dist = 0.9 * r / Math.sin(THREE.MathUtils.degToRad(camera.fov / 2));
    var dir = new THREE.Vector3().fromArray(data.camera_dir).normalize();
    camera.position.copy(sphere.center).addScaledVector(dir, dist);
    camera.near = dist / 100; camera.far = dist * 10;
    camera.updateProjectionMatrix();
    controls.target.copy(sphere.center);
    controls.update();
    var up = new THREE.Vector3().fromArray(data.up), low = Infinity;
    [box.min.x, box.max.x].forEach(function (x) { [box.min.y, box.max.y].forEach(function (y) {
      [box.min.z, box.max.z].forEach(function (z) { low = Math.min(low, up.x * x + up.y * y + up.z * z); }); }); });
    var step = Math.pow(10, Math.floor(Math.log10(r / 2)));  // a round cell size: 4 to 40 cells across
    var cells = 2 * Math.ceil(r / step);
    var grid = new THREE.GridHelper(cells * step, cells, 0xb8c0c8, 0xdde1e5);
    grid.quaternion.setFromUnitVectors(new THREE.Vector3(0, 1, 0), up);
    grid.position.copy(sphere.center).addScaledVector(up, low - up.dot(sphere.center));
    scene.add(grid);
  }

  function legend(root, data) {
    var ul = root.querySelector(".view3d-legend");
    data.motions.forEach(function (m) {
      var li = document.createElement("li"), sw = document.createElement("span");
      sw.className = "view3d-swatch";
      sw.style.background = "#" + m.color.toString(16).padStart(6, "0");
      sw.style.opacity = Math.max(m.opacity, 0.35);
      li.appendChild(sw);
      li.appendChild(document.createTextNode(m.label + (m.opacity < 1 ? " (ghost)" : "")));
      ul.appendChild(li);
    });
  }

  V.mount = function (id) {
    var root = document.getElementById(id);
    var data = JSON.parse(document.getElementById(id + "-data").textContent);
    var box = root.querySelector(".view3d-canvas");
    if (!webglAvailable()) {
      box.textContent = "The 3-D view needs WebGL, which this browser does not provide.";
      root.dataset.state = "no-webgl";
      return null;
    }
    var renderer = new THREE.WebGLRenderer({antialias: true, preserveDrawingBuffer: true});
    renderer.setPixelRatio(window.devicePixelRatio || 1);
    box.appendChild(renderer.domElement);
    var scene = new THREE.Scene();
    scene.background = new THREE.Color(0xf6f7f9);
    var camera = new THREE.PerspectiveCamera(35, 1, 0.01, 100);
    camera.up.fromArray(data.up);
    scene.add(new THREE.HemisphereLight(0xffffff, 0x8090a0, 1.6));
    var sun = new THREE.DirectionalLight(0xffffff, 1.8);
    sun.position.set(0.4, 0.3, 1.0);
    camera.add(sun);  // a headlight: the side the camera sees is always lit
    scene.add(camera);
    var geoms = data.shapes.map(geometry);
    var copies = data.motions.map(function (m, i) { return buildCopy(scene, data, geoms, m, i); });
    var controls = new V.OrbitControls(camera, renderer.domElement);
    var slider = root.querySelector(".view3d-scrub"), label = root.querySelector(".view3d-time");
    var button = root.querySelector(".view3d-play");
    var frame = 0, playing = false, t0wall = 0, t0sim = 0;
    var tEnd = data.t0 + (data.frames - 1) * data.dt;

    function render() { renderer.render(scene, camera); }
    function resize() {
      var w = Math.max(box.clientWidth, 100), h = Math.max(box.clientHeight, 100);
      renderer.setSize(w, h, true);
      camera.aspect = w / h;
      camera.updateProjectionMatrix();
      render();
    }
    function setFrame(k) {
      frame = Math.min(Math.max(Math.round(k), 0), data.frames - 1);
      copies.forEach(function (c) { setPoses(c, frame); });
      root.dataset.frame = String(frame);
      slider.value = String(frame);
      label.textContent = "t = " + (data.t0 + frame * data.dt).toFixed(3) + " s of " + tEnd.toFixed(3) + " s" +
        (data.speed < 1 ? " (plays at " + data.speed.toPrecision(2) + "x)" : "");
      render();
    }
    function setTime(t) { setFrame((t - data.t0) / data.dt); }
    function tick(now) {
      if (!playing) return;
      var t = t0sim + data.speed * (now - t0wall) / 1000;
      setTime(t);
      if (t >= tEnd) { pause(); return; }
      requestAnimationFrame(tick);
    }
    function play() {
      if (frame >= data.frames - 1) setFrame(0);
      playing = true; button.textContent = "Pause";
      t0wall = performance.now(); t0sim = data.t0 + frame * data.dt;
      requestAnimationFrame(tick);
    }
    function pause() { playing = false; button.textContent = "Play"; }
    function fromHash() {
      var m = /(?:^#|[#&])t=([-+0-9.eE]+)/.exec(window.location.hash);
      if (m) { pause(); setTime(parseFloat(m[1])); }
    }

    controls.addEventListener("change", render);
    slider.max = String(data.frames - 1);
    slider.addEventListener("input", function () { pause(); setFrame(parseInt(slider.value, 10)); });
    button.addEventListener("click", function () { if (playing) pause(); else play(); });
    window.addEventListener("resize", resize);
    window.addEventListener("hashchange", fromHash);
    legend(root, data);
    fitCamera(camera, controls, copies, data, scene);
    resize();
    setFrame(0);
    fromHash();
    var api = {setTime: setTime, setFrame: setFrame, play: play, pause: pause,
               frame: function () { return frame; }, frames: data.frames, t0: data.t0, dt: data.dt};
    root.dataset.state = "ready";
    V.views[id] = api;
    window.view3d = api;  // the last view mounted (a report has one)
    return api;
  };
})();
