//! Files on the web build: the browser's file picker for your own scene ([`pick_files`], read
//! asynchronously, collected by [`take_picked`]) and downloads of exports ([`download`]: a Blob
//! behind an object URL clicked through a temporary `<a download>`).

use std::cell::RefCell;

use wasm_bindgen::{JsCast as _, JsValue};

use crate::dropped_files::GivenFile;
thread_local! {
    static PICKED: RefCell<Option<Result<Vec<GivenFile>, String>>> = const { RefCell::new(None) };
}

use crate::web_storage::js_error;

/// Offers `text` as a download named `name`.
pub fn download(name: &str, mime: &str, text: &str) -> Result<(), String> {
    let window = web_sys::window().ok_or("no window")?;
    let document = window.document().ok_or("no document")?;
    let parts = js_sys::Array::of1(&JsValue::from_str(text));
    let props = web_sys::BlobPropertyBag::new();
    props.set_type(mime);
    let blob = web_sys::Blob::new_with_str_sequence_and_options(&parts, &props)
        .map_err(|e| js_error(&e))?;
    let url = web_sys::Url::create_object_url_with_blob(&blob).map_err(|e| js_error(&e))?;
    let a = document
        .create_element("a")
        .map_err(|e| js_error(&e))?
        .dyn_into::<web_sys::HtmlAnchorElement>()
        .map_err(|_| "cannot make a link")?;
    a.set_href(&url);
    a.set_download(name);
    a.click();
    web_sys::Url::revoke_object_url(&url).map_err(|e| js_error(&e))?;
    Ok(())
}

/// Opens the browser's file picker for a colour image, optionally a depth PNG and intrinsics.
pub fn pick_files() -> Result<(), String> {
    let document = web_sys::window()
        .and_then(|w| w.document())
        .ok_or("no document")?;
    let input = document
        .create_element("input")
        .map_err(|e| js_error(&e))?
        .dyn_into::<web_sys::HtmlInputElement>()
        .map_err(|_| "cannot make a file input")?;
    input.set_type("file");
    input.set_multiple(true);
    input.set_accept("image/png,image/jpeg,.ppm,.json,.txt");
    let target = input.clone();
    // A once-closure: freed when the picker reports its files.
    let on_change = wasm_bindgen::closure::Closure::once_into_js(move || {
        let files: Vec<web_sys::File> = match target.files() {
            Some(list) => (0..list.length()).filter_map(|i| list.get(i)).collect(),
            None => Vec::new(),
        };
        wasm_bindgen_futures::spawn_local(async move {
            let mut out = Vec::new();
            for f in files {
                match wasm_bindgen_futures::JsFuture::from(f.array_buffer()).await {
                    Ok(buf) => out.push(GivenFile {
                        name: f.name(),
                        bytes: js_sys::Uint8Array::new(&buf).to_vec(),
                    }),
                    Err(e) => {
                        let msg = format!("cannot read {}: {}", f.name(), js_error(&e));
                        PICKED.with(|p| *p.borrow_mut() = Some(Err(msg)));
                        return;
                    }
                }
            }
            PICKED.with(|p| *p.borrow_mut() = Some(Ok(out)));
        });
    });
    input.set_onchange(Some(on_change.unchecked_ref()));
    input.click();
    Ok(())
}

/// Reads files dropped on the page (asynchronously; [`take_picked`] collects them).
pub fn read_dropped(files: Vec<egui::DroppedFileHandle>) {
    wasm_bindgen_futures::spawn_local(async move {
        let mut out = Vec::new();
        for f in files {
            let name = f
                .path()
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            match f.bytes_async().await {
                Ok(bytes) => out.push(GivenFile { name, bytes }),
                Err(e) => {
                    PICKED
                        .with(|p| *p.borrow_mut() = Some(Err(format!("cannot read {name}: {e}"))));
                    return;
                }
            }
        }
        PICKED.with(|p| *p.borrow_mut() = Some(Ok(out)));
    });
}

/// The files the picker read, or that were dropped, since the last call.
pub fn take_picked() -> Option<Result<Vec<GivenFile>, String>> {
    PICKED.with(|p| p.borrow_mut().take())
}
