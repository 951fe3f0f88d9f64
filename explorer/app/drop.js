// The drop zone of explorer's app (an anywidget ES module, no build step): drop two image
// files on it and their bytes go to the kernel, which keeps them as an own pair and loads it
// (explorer/app/drop.py).
//
// JS -> Python, in order: {type: "begin", id, names, sizes} (every drop, however many files),
// then for each of the two files its bytes in chunks of CHUNK bytes,
// {type: "chunk", id, file, offset} with one buffer (a websocket message stays small),
// then {type: "end", id}. Python -> JS: pair_name (the loaded pair, as data-pair on
// .ex-drop), message (what the zone says) and busy (data-busy "1" while a drop loads).

const CHUNK = 1 << 20;

function render({ model, el }) {
  const zone = document.createElement("div");
  zone.className = "ex-drop";
  const text = document.createElement("span");
  text.className = "ex-drop-text";
  zone.appendChild(text);
  el.appendChild(zone);
  let seq = 0;
  const show = () => {
    zone.dataset.pair = model.get("pair_name");
    zone.dataset.busy = model.get("busy") ? "1" : "0";
    text.textContent = model.get("message");
  };
  model.on("change:pair_name", show);
  model.on("change:message", show);
  model.on("change:busy", show);
  show();
  const over = (e) => {
    e.preventDefault();
    if (e.dataTransfer) e.dataTransfer.dropEffect = "copy";
    zone.classList.add("ex-drop-over");
  };
  zone.addEventListener("dragenter", over);
  zone.addEventListener("dragover", over);
  zone.addEventListener("dragleave", () => zone.classList.remove("ex-drop-over"));
  zone.addEventListener("drop", async (e) => {
    e.preventDefault();
    e.stopPropagation(); // JupyterLab would otherwise open the files itself
    zone.classList.remove("ex-drop-over");
    const files = [...((e.dataTransfer && e.dataTransfer.files) || [])];
    const id = ++seq;
    model.send({ type: "begin", id, names: files.map((f) => f.name), sizes: files.map((f) => f.size) });
    if (files.length !== 2) return;
    for (let k = 0; k < 2; k++) {
      const buf = await files[k].arrayBuffer();
      for (let off = 0; off < buf.byteLength; off += CHUNK) {
        model.send({ type: "chunk", id, file: k, offset: off }, undefined, [buf.slice(off, off + CHUNK)]);
      }
    }
    model.send({ type: "end", id });
  });
}

export default { render };
