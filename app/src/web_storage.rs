//! The session in the browser's IndexedDB (web build): local storage has small quotas (about
//! 5 MB) and throws when full; IndexedDB's quota is a share of the disk and its failures arrive as
//! events, so a full store never crashes the app.
//!
//! The method:
//! - At start the store opens database `lilac-studio`, object store `sessions`, and reads key
//!   `session` ([`IdbSessions::open`]). Until that read is done the app works on the session from
//!   local storage (older builds kept it there), so nothing is lost on the first run of this one.
//! - Every save writes the whole session JSON in one readwrite transaction
//!   ([`IdbSessions::write`]); transactions on one store run in the order they were made, so the
//!   newest write lands last. Writes made before the read finished wait for it.
//! - A transaction that aborts (`QuotaExceededError` when the disk share is used up, or any other
//!   error) sets [`IdbSessions::status`]'s error, which the app shows until a later write succeeds.
//!   The session stays in memory, so no edit is lost; the session can be exported as a download.
//!
//! JS callbacks are the `resolve`/`reject` functions of promises awaited with
//! `wasm-bindgen-futures`, so no Rust closure is leaked per write.

use std::cell::RefCell;
use std::rc::Rc;

use js_sys::Promise;
use wasm_bindgen::{JsCast as _, JsValue};
use wasm_bindgen_futures::JsFuture;
use web_sys::{IdbDatabase, IdbRequest, IdbTransaction, IdbTransactionMode};

const DB_NAME: &str = "lilac-studio";
const STORE: &str = "sessions";
const KEY: &str = "session";

/// What the store knows so far.
#[derive(Clone, Debug, Default)]
pub struct IdbStatus {
    /// The initial read: `None` while it runs; `Some(Ok(None))` when nothing was stored.
    pub loaded: Option<Result<Option<String>, String>>,
    /// The latest failure to open or write (cleared by a successful write).
    pub error: Option<String>,
    /// Writes that completed.
    pub writes_done: u64,
}

#[derive(Default)]
struct Inner {
    db: Option<IdbDatabase>,
    status: IdbStatus,
    /// The newest JSON asked for before the database was open.
    waiting: Option<String>,
}

/// A handle on the IndexedDB session store (cheap to clone).
#[derive(Clone, Default)]
pub struct IdbSessions {
    inner: Rc<RefCell<Inner>>,
}

/// A JavaScript error as text (a `DOMException` or `Error` as its name and message, without the
/// stack).
pub(crate) fn js_error(e: &JsValue) -> String {
    if let Some(d) = e.dyn_ref::<web_sys::DomException>() {
        return format!("{}: {}", d.name(), d.message());
    }
    if let Some(err) = e.dyn_ref::<js_sys::Error>() {
        return format!(
            "{}: {}",
            String::from(err.name()),
            String::from(err.message())
        );
    }
    e.as_string().unwrap_or_else(|| format!("{e:?}"))
}

/// A promise settled by a request's success (with its result) or error.
fn request_promise(req: &IdbRequest) -> Promise {
    Promise::new(&mut |resolve, reject| {
        req.set_onsuccess(Some(&resolve));
        req.set_onerror(Some(&reject));
    })
}

/// A promise settled when a transaction completes or aborts.
fn transaction_promise(tx: &IdbTransaction) -> Promise {
    Promise::new(&mut |resolve, reject| {
        tx.set_oncomplete(Some(&resolve));
        tx.set_onerror(Some(&reject));
        tx.set_onabort(Some(&reject));
    })
}

/// The message for a failed write: quota errors get advice.
fn write_error(tx: &IdbTransaction, e: &JsValue) -> String {
    let name = tx.error().map(|d| d.name()).unwrap_or_default();
    if name == "QuotaExceededError" {
        "the browser's storage is full: your edits are kept in this tab only; download the \
         session (Export session) or free some space"
            .into()
    } else {
        let detail = tx
            .error()
            .map(|d| format!("{}: {}", d.name(), d.message()))
            .unwrap_or_else(|| js_error(e));
        format!("cannot save the session in the browser ({detail}); your edits are kept in this tab only")
    }
}

async fn open_db() -> Result<IdbDatabase, String> {
    let window = web_sys::window().ok_or("no window")?;
    let factory = window
        .indexed_db()
        .map_err(|e| js_error(&e))?
        .ok_or("this browser has no IndexedDB")?;
    let req = factory
        .open_with_u32(DB_NAME, 1)
        .map_err(|e| js_error(&e))?;
    // Creates the object store on first use (a once-closure: freed when called; the database is
    // opened once per page).
    let upgrade =
        wasm_bindgen::closure::Closure::once_into_js(move |e: web_sys::IdbVersionChangeEvent| {
            let db = e
                .target()
                .and_then(|t| t.dyn_into::<IdbRequest>().ok())
                .and_then(|r| r.result().ok())
                .and_then(|r| r.dyn_into::<IdbDatabase>().ok());
            // Version 1 is the only version: an upgrade is the database's creation.
            if let Some(db) = db {
                if let Err(e) = db.create_object_store(STORE) {
                    log::error!("cannot create the session store: {}", js_error(&e));
                }
            }
        });
    req.set_onupgradeneeded(Some(upgrade.unchecked_ref()));
    let result = JsFuture::from(request_promise(&req)).await.map_err(|_| {
        req.error()
            .ok()
            .flatten()
            .map(|d| format!("{}: {}", d.name(), d.message()))
            .unwrap_or_else(|| "cannot open IndexedDB".into())
    })?;
    let _ = result;
    req.result()
        .map_err(|e| js_error(&e))?
        .dyn_into::<IdbDatabase>()
        .map_err(|_| "IndexedDB gave no database".to_string())
}

async fn read(db: &IdbDatabase) -> Result<Option<String>, String> {
    let tx = db.transaction_with_str(STORE).map_err(|e| js_error(&e))?;
    let store = tx.object_store(STORE).map_err(|e| js_error(&e))?;
    let req = store
        .get(&JsValue::from_str(KEY))
        .map_err(|e| js_error(&e))?;
    let v = JsFuture::from(request_promise(&req))
        .await
        .map_err(|e| js_error(&e))?;
    let _ = v;
    let v = req.result().map_err(|e| js_error(&e))?;
    Ok(v.as_string())
}

impl IdbSessions {
    /// Opens the database and starts reading the stored session (see [`IdbStatus::loaded`]).
    pub fn open() -> Self {
        let me = Self::default();
        let inner = me.inner.clone();
        wasm_bindgen_futures::spawn_local(async move {
            match open_db().await {
                Ok(db) => {
                    let loaded = read(&db).await;
                    let waiting = {
                        let mut i = inner.borrow_mut();
                        i.db = Some(db);
                        i.status.loaded = Some(loaded);
                        i.waiting.take()
                    };
                    if let Some(json) = waiting {
                        Self { inner }.write(json);
                    }
                }
                Err(e) => {
                    let mut i = inner.borrow_mut();
                    i.status.loaded = Some(Err(e.clone()));
                    i.status.error = Some(format!(
                        "cannot open the browser's session store ({e}); your edits are kept in this tab only"
                    ));
                }
            }
        });
        me
    }

    /// What is known so far.
    pub fn status(&self) -> IdbStatus {
        self.inner.borrow().status.clone()
    }

    /// True once the database is open (so local storage need not hold the session any more).
    pub fn is_open(&self) -> bool {
        self.inner.borrow().db.is_some()
    }

    /// Writes the session JSON (asynchronously; failures land in [`Self::status`]).
    pub fn write(&self, json: String) {
        let db = {
            let mut i = self.inner.borrow_mut();
            match &i.db {
                Some(db) => db.clone(),
                None => {
                    if i.status.loaded.is_none() {
                        i.waiting = Some(json);
                    }
                    return;
                }
            }
        };
        let inner = self.inner.clone();
        let tx = match db.transaction_with_str_and_mode(STORE, IdbTransactionMode::Readwrite) {
            Ok(tx) => tx,
            Err(e) => {
                inner.borrow_mut().status.error = Some(format!(
                    "cannot save the session in the browser ({}); your edits are kept in this tab only",
                    js_error(&e)
                ));
                return;
            }
        };
        let put = tx
            .object_store(STORE)
            .and_then(|s| s.put_with_key(&JsValue::from_str(&json), &JsValue::from_str(KEY)));
        if let Err(e) = put {
            // A put can throw synchronously too (e.g. a closing database).
            inner.borrow_mut().status.error = Some(write_error(&tx, &e));
            return;
        }
        let done = transaction_promise(&tx);
        wasm_bindgen_futures::spawn_local(async move {
            let r = JsFuture::from(done).await;
            let mut i = inner.borrow_mut();
            match r {
                Ok(_) => {
                    i.status.writes_done += 1;
                    i.status.error = None;
                }
                Err(e) => i.status.error = Some(write_error(&tx, &e)),
            }
        });
    }
}
